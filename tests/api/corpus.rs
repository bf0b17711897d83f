//! Real CVAT exports that may not be redistributed, read in place from the opt-in corpus
//! (`GAZELAB_CVAT_CORPUS`, which CI sets); the EyeLink corpus is read by `eyelink.rs`.

use gazelab::scene::cvat::{CvatError, parse};

use crate::fixtures::Corpus;

fn read(name: &str) -> Option<String> {
    Corpus::Cvat
        .file("real_cvat_exports", name)
        .map(|b| String::from_utf8(b).unwrap())
}

#[test]
fn real_cvat_exports_read_their_keyframes_and_outside() {
    // A CVAT 2020 export re-serialised by ElementTree: 2 `head` tracks, 30 keyframes among
    // 140 boxes, repeated outside keyframes.
    if let Some(xml) = read("mmaaz60-cvat_id_switch_solution__annotations.xml") {
        let tracks = parse(&xml).unwrap();
        assert_eq!(tracks.len(), 2);
        assert!(tracks.iter().all(|t| t.label == "head"));
        let keyframes: usize = tracks.iter().map(|t| t.keyframes.len()).sum();
        assert_eq!(keyframes, 30);
        assert!(tracks.iter().any(|t| t.keyframes.iter().any(|k| k.outside)));
    }
    // Datumaro's test asset: one box track among a points and a polyline track.
    if let Some(xml) = read("openvinotoolkit-datumaro__for_video__annotations.xml") {
        let tracks = parse(&xml).unwrap();
        assert_eq!(tracks.len(), 3);
        assert_eq!(tracks.iter().filter(|t| !t.keyframes.is_empty()).count(), 1);
    }
    if let Some(xml) = read("AmnyamNyam-CVAT_Visualisation__annotations.xml") {
        assert_eq!(parse(&xml).unwrap_err(), CvatError::ForImages);
    }
}
