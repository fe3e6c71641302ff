//! The contract between the ArUcoGlide pipeline's processes.
//!
//! Every message here crosses a process boundary through iceoryx2 shared memory, so each one is
//! `#[repr(C)]`, [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend), free of pointers and heap
//! data, and has a fixed size. Booleans and enums travel as integers (`u8` / `u32`) because a
//! corrupt or foreign writer must never be able to place an invalid `bool` or enum discriminant
//! in our address space; each such field has a typed accessor that returns `None` for a value
//! this version does not know, and consumers treat `None` as "no data" (FDCM). Each is also
//! `bytemuck::Pod`, which the compiler checks: no padding, and any bytes of its size are a
//! value, so a recording (`glide-record`) keeps a message as its bytes and reads them back
//! exactly.
//!
//! Units are SI everywhere (metres, radians, seconds, nanoseconds of `CLOCK_MONOTONIC`), and
//! every spatial field names its frame in its suffix:
//! - `_cam`: the camera's optical frame (OpenCV convention: x right, y down, z forward);
//! - `_base`: the UR10's base frame;
//! - `_marker`: the frame of an ArUco marker (x right, y up, z out of its printed face).
//!
//! Rotations are Rodrigues vectors (axis × angle, radians) of the rotation that maps vectors
//! of the named child frame into the parent frame, e.g. `marker_rotation_cam` maps marker-frame
//! vectors into the camera frame (OpenCV's `rvec`).
//!
//! Every message type's iceoryx2 type name carries its own layout version
//! (`glide::HandObservation/v2`), so processes built with two different layouts of a type
//! refuse to connect instead of misreading each other's bytes; [`CONTRACT_VERSION`] is the
//! version of the whole set (recordings carry it). `tests/layouts.rs` keeps both honest: it
//! fails when a struct's fields or size change without its name's version and the contract's
//! being bumped (the layouts of the current version are in `tests/layouts.golden`).

mod messages;
mod names;
mod stamp;

pub use messages::*;
pub use names::{InstanceNameError, ServiceNames, StageId, validate_instance_name};
pub use stamp::{Stamp, monotonic_now_ns};

/// Version of the set of message layouts: bumped with any type's own version (the `/vN` of its
/// type name) whenever a message's fields change; `tests/layouts.rs` fails otherwise.
pub const CONTRACT_VERSION: u32 = 5;
