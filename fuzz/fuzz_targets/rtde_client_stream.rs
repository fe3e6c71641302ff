//! Fuzz target: controller → client RTDE byte streams (`Decoder<ToClient>`), in input-chosen
//! chunks, with re-encode round trips and recipe-driven data-package decoding. See
//! `glide_fuzz::rtde` for the input layout and the properties checked.
#![no_main]

use glide_rtde::ToClient;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| glide_fuzz::rtde::run::<ToClient>(data));
