//! The EyeLink parser must refuse any input with an error, never panic or hang.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(recording) = gazelab::eyelink::parse(data) {
        // Whatever parses must also summarise and frame without panicking.
        let _ = recording.summary();
        for block in &recording.blocks {
            let _ = block.missing();
        }
    }
});
