//! The kernel ABI `<linux/videodev2.h>` gives: the structs the enumeration ioctls fill (sizes
//! asserted at compile time), their flags and type constants, and the ioctl numbers.

/// `struct v4l2_capability` (`VIDIOC_QUERYCAP`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct V4l2Capability {
    /// Driver name, NUL-terminated.
    pub driver: [u8; 16],
    /// Device name, NUL-terminated.
    pub card: [u8; 32],
    /// Bus location, NUL-terminated.
    pub bus_info: [u8; 32],
    /// Driver version (`KERNEL_VERSION`).
    pub version: u32,
    /// Capabilities of the whole physical device.
    pub capabilities: u32,
    /// Capabilities of this node (valid when `capabilities` has `V4L2_CAP_DEVICE_CAPS`).
    pub device_caps: u32,
    /// Reserved.
    pub reserved: [u32; 3],
}

/// `struct v4l2_fmtdesc` (`VIDIOC_ENUM_FMT`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct V4l2Fmtdesc {
    /// Index to enumerate (set by the caller).
    pub index: u32,
    /// Buffer type (set by the caller).
    pub type_: u32,
    /// `V4L2_FMT_FLAG_*`.
    pub flags: u32,
    /// Human-readable description, NUL-terminated.
    pub description: [u8; 32],
    /// The FourCC.
    pub pixelformat: u32,
    /// Media bus code (newer kernels; 0 otherwise).
    pub mbus_code: u32,
    /// Reserved.
    pub reserved: [u32; 3],
}

/// `struct v4l2_frmsizeenum` (`VIDIOC_ENUM_FRAMESIZES`); the union is kept as six words:
/// `discrete = {width, height}`, `stepwise = {min_width, max_width, step_width, min_height,
/// max_height, step_height}`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct V4l2Frmsizeenum {
    /// Index to enumerate (set by the caller).
    pub index: u32,
    /// The FourCC (set by the caller).
    pub pixel_format: u32,
    /// `V4L2_FRMSIZE_TYPE_*`.
    pub type_: u32,
    /// The union.
    pub u: [u32; 6],
    /// Reserved.
    pub reserved: [u32; 2],
}

/// `struct v4l2_frmivalenum` (`VIDIOC_ENUM_FRAMEINTERVALS`); the union is kept as six words:
/// `discrete = {numerator, denominator}`, `stepwise = {min, max, step}` as three fractions.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct V4l2Frmivalenum {
    /// Index to enumerate (set by the caller).
    pub index: u32,
    /// The FourCC (set by the caller).
    pub pixel_format: u32,
    /// Frame width (set by the caller).
    pub width: u32,
    /// Frame height (set by the caller).
    pub height: u32,
    /// `V4L2_FRMIVAL_TYPE_*`.
    pub type_: u32,
    /// The union.
    pub u: [u32; 6],
    /// Reserved.
    pub reserved: [u32; 2],
}

// The kernel's sizes (they are part of the ioctl numbers, so a mismatch would be EINVAL or worse).
const _: () = assert!(std::mem::size_of::<V4l2Capability>() == 104);
const _: () = assert!(std::mem::size_of::<V4l2Fmtdesc>() == 64);
const _: () = assert!(std::mem::size_of::<V4l2Frmsizeenum>() == 44);
const _: () = assert!(std::mem::size_of::<V4l2Frmivalenum>() == 52);

impl V4l2Capability {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            driver: [0; 16],
            card: [0; 32],
            bus_info: [0; 32],
            version: 0,
            capabilities: 0,
            device_caps: 0,
            reserved: [0; 3],
        }
    }
}
impl V4l2Fmtdesc {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            index: 0,
            type_: 0,
            flags: 0,
            description: [0; 32],
            pixelformat: 0,
            mbus_code: 0,
            reserved: [0; 3],
        }
    }
}
impl V4l2Frmsizeenum {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            index: 0,
            pixel_format: 0,
            type_: 0,
            u: [0; 6],
            reserved: [0; 2],
        }
    }
}
impl V4l2Frmivalenum {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            index: 0,
            pixel_format: 0,
            width: 0,
            height: 0,
            type_: 0,
            u: [0; 6],
            reserved: [0; 2],
        }
    }
}

/// `V4L2_CAP_VIDEO_CAPTURE`.
pub const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
/// `V4L2_CAP_META_CAPTURE`.
pub const CAP_META_CAPTURE: u32 = 0x0080_0000;
/// `V4L2_CAP_DEVICE_CAPS`: `device_caps` is filled in.
pub const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
/// `V4L2_BUF_TYPE_VIDEO_CAPTURE`.
pub const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
/// `V4L2_FRMSIZE_TYPE_DISCRETE` (also `V4L2_FRMIVAL_TYPE_DISCRETE`).
pub const TYPE_DISCRETE: u32 = 1;
/// `V4L2_FRMSIZE_TYPE_CONTINUOUS` (also `V4L2_FRMIVAL_TYPE_CONTINUOUS`).
pub const TYPE_CONTINUOUS: u32 = 2;
/// `V4L2_FRMSIZE_TYPE_STEPWISE` (also `V4L2_FRMIVAL_TYPE_STEPWISE`).
pub const TYPE_STEPWISE: u32 = 3;
/// `V4L2_FMT_FLAG_COMPRESSED`.
pub const FMT_FLAG_COMPRESSED: u32 = 0x0001;
/// `V4L2_FMT_FLAG_EMULATED` (converted by libv4l, not the hardware's).
pub const FMT_FLAG_EMULATED: u32 = 0x0002;
/// Bit 31 of a FourCC: the big-endian variant (`v4l2_fourcc_be`).
pub(super) const FOURCC_BE: u32 = 1 << 31;

// `_IOC` of `<asm-generic/ioctl.h>`; powerpc, mips and sparc encode the direction differently.
#[cfg(not(any(
    target_arch = "powerpc",
    target_arch = "powerpc64",
    target_arch = "mips",
    target_arch = "mips64",
    target_arch = "sparc",
    target_arch = "sparc64"
)))]
mod ioc {
    pub const SIZE_BITS: u32 = 14;
    pub const DIR_SHIFT: u32 = 30;
    pub const READ: u32 = 2;
    pub const WRITE: u32 = 1;
}
#[cfg(any(
    target_arch = "powerpc",
    target_arch = "powerpc64",
    target_arch = "mips",
    target_arch = "mips64",
    target_arch = "sparc",
    target_arch = "sparc64"
))]
mod ioc {
    pub const SIZE_BITS: u32 = 13;
    pub const DIR_SHIFT: u32 = 29;
    pub const READ: u32 = 2;
    pub const WRITE: u32 = 4;
}

/// `_IOC(dir, 'V', nr, size)`.
const fn vidioc(dir: u32, nr: u32, size: usize) -> u32 {
    assert!(size < (1 << ioc::SIZE_BITS));
    (dir << ioc::DIR_SHIFT) | ((size as u32) << 16) | ((b'V' as u32) << 8) | nr
}

/// `_IOR('V', 0, struct v4l2_capability)`.
pub const VIDIOC_QUERYCAP: u32 = vidioc(ioc::READ, 0, std::mem::size_of::<V4l2Capability>());
/// `_IOWR('V', 2, struct v4l2_fmtdesc)`.
pub const VIDIOC_ENUM_FMT: u32 = vidioc(
    ioc::READ | ioc::WRITE,
    2,
    std::mem::size_of::<V4l2Fmtdesc>(),
);
/// `_IOWR('V', 74, struct v4l2_frmsizeenum)`.
pub const VIDIOC_ENUM_FRAMESIZES: u32 = vidioc(
    ioc::READ | ioc::WRITE,
    74,
    std::mem::size_of::<V4l2Frmsizeenum>(),
);
/// `_IOWR('V', 75, struct v4l2_frmivalenum)`.
pub const VIDIOC_ENUM_FRAMEINTERVALS: u32 = vidioc(
    ioc::READ | ioc::WRITE,
    75,
    std::mem::size_of::<V4l2Frmivalenum>(),
);
