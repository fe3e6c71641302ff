//! Fuzz target: wearable serial-link bytes through the streaming frame decoder (byte by byte),
//! plus `parse` and `cobs_decode` on the whole input. See `glide_fuzz::wearable` for the
//! properties checked.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| glide_fuzz::wearable::run(data));
