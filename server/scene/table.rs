//! The dense views as CSV tables: one row per visible region per frame, and one row of 28
//! features per frame. Shared by the API's downloads and the synthetic study's files.

use super::{FEATURES, REGIONS, Rect, Slot};

/// `p1.present`, `p1.distance_m`, … in the features' order.
pub fn feature_names() -> Vec<String> {
    (1..=4)
        .flat_map(|p| super::STATE_NAMES.iter().map(move |n| format!("p{p}.{n}")))
        .collect()
}

use std::io::{self, Write};

use crate::sheet::write_csv;

pub fn regions_csv(rows: &[[Option<Rect>; REGIONS]]) -> Vec<u8> {
    let mut out = Vec::new();
    write_regions_csv(rows.iter().copied(), &mut out).expect("in memory");
    out
}

/// One row per visible region per frame, written to `out` as the rows come.
pub fn write_regions_csv(
    rows: impl Iterator<Item = [Option<Rect>; REGIONS]>,
    out: impl Write,
) -> io::Result<()> {
    let header = ["frame", "slot", "x", "y", "w", "h"]
        .map(String::from)
        .to_vec();
    let records = rows.enumerate().flat_map(|(k, row)| {
        Slot::ALL.iter().zip(row).filter_map(move |(slot, r)| {
            r.map(|r| {
                vec![
                    k.to_string(),
                    slot.name(),
                    r.x.to_string(),
                    r.y.to_string(),
                    r.w.to_string(),
                    r.h.to_string(),
                ]
            })
        })
    });
    write_csv(out, header, records)
}

pub fn features_csv(rows: &[[f32; FEATURES]]) -> Vec<u8> {
    let mut out = Vec::new();
    write_features_csv(rows.iter().copied(), &mut out).expect("in memory");
    out
}

/// One row of 28 features per frame, written to `out` as the rows come.
pub fn write_features_csv(
    rows: impl Iterator<Item = [f32; FEATURES]>,
    out: impl Write,
) -> io::Result<()> {
    let header = std::iter::once("frame".to_owned())
        .chain(feature_names())
        .collect();
    let records = rows.enumerate().map(|(k, row)| {
        std::iter::once(k.to_string())
            .chain(row.iter().map(|v| v.to_string()))
            .collect()
    });
    write_csv(out, header, records)
}
