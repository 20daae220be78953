//! `#[repr(C)]` zero-copy records and the user header shared by every stream.
//!
//! The layouts are the wire contract *and* the MCAP payload: the recorder writes
//! a received slice as it is and describes it with `foxglove.PointCloud`
//! `PackedElementField`s at the byte offsets listed in [`ParticleRecord::FIELDS`]
//! and [`FtleRecord::FIELDS`]. Change a layout and those tables together.

use core::mem::{offset_of, size_of};
use iceoryx2::prelude::ZeroCopySend;
use sph_core::{FrameView, Vector};

/// Header flag: this message ends the stream; it carries no records and
/// [`FrameHeader::count`] holds the number of frames the publisher sent before it.
pub const HEADER_END: u32 = 1;
/// Header flag on an end marker: the publisher stopped because of an error
/// (a lost subscriber, a signal, a failed solver step), not at the scene's end.
pub const HEADER_ABORTED: u32 = 2;

/// Kind of an FTLE message in [`FrameHeader::kind`].
pub mod kind {
    /// A particle frame from the solver.
    pub const PARTICLES: u32 = 0;
    /// Backward FTLE⁽⁻⁾ of a frame (reference configuration in the past).
    pub const FTLE_BACKWARD: u32 = 1;
    /// Forward FTLE⁽⁺⁾ of a frame (partner configuration in the future).
    pub const FTLE_FORWARD: u32 = 2;
    /// The rigid-body states of an output (one [`crate::BodyRecord`] per body).
    pub const BODIES: u32 = 3;
    /// The probe samples of one solver instant (one
    /// [`crate::ProbeRecord`] per value).
    pub const PROBES: u32 = 4;
    /// The run's particle counts, once at its end (one
    /// [`crate::CountsRecord`]).
    pub const COUNTS: u32 = 5;
}

/// Per-particle flag bits of an [`FtleRecord`].
pub mod ftle_flags {
    /// The particle has no partner at the other instant (outflow, recycled,
    /// newly split); its `ftle` is NaN and must not be used.
    pub const UNMATCHED: u32 = 1;
    /// The deformation gradient was ill-conditioned or had too few neighbours;
    /// the value is whatever the library returned for a degenerate point.
    pub const DEGENERATE: u32 = 1 << 1;
}

/// User header of every message (particle frames and FTLE frames).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::FrameHeader/2")]
#[repr(C)]
pub struct FrameHeader {
    /// Run identifier chosen by `launch` (or the solver's `--run-id`).
    pub run_id: u64,
    /// Hash of the scene file text, so consumers can tell runs apart.
    pub scene_hash: u64,
    /// Output frame index this message belongs to (for FTLE: the evaluated frame).
    pub index: u64,
    /// Solver step count at that frame.
    pub step: u64,
    /// Simulation time of the frame (s).
    pub time: f64,
    /// Last solver time step (s).
    pub dt: f64,
    /// Smoothing length h (m); the kernel support is 2h.
    pub h: f64,
    /// FTLE integration time |T| (s); 0 for particle frames.
    pub horizon: f64,
    /// Initial particle spacing Δx (m), so h/Δx and per-particle lengths
    /// can be read off a frame; 0 where the publisher does not know it.
    pub dx: f64,
    /// Number of records in the slice; for an end marker the frames sent.
    pub count: u64,
    /// Spatial dimension (2 or 3).
    pub dim: u32,
    /// [`kind`] of the message.
    pub kind: u32,
    /// Header flags ([`HEADER_END`]).
    pub flags: u32,
    /// Padding, always 0.
    pub reserved: u32,
}

/// One fluid particle of a frame. Vectors are padded to three components
/// (z = 0 in 2D) so 2D and 3D frames share one layout. 112 bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::ParticleRecord/1")]
#[repr(C)]
pub struct ParticleRecord {
    /// Position x (m).
    pub pos: [f64; 3],
    /// Velocity (m/s).
    pub vel: [f64; 3],
    /// FTLE reference position X (m).
    pub ref_pos: [f64; 3],
    /// Density (kg/m^D).
    pub rho: f64,
    /// Pressure (Pa).
    pub pressure: f64,
    /// Volume ΔV (m^D).
    pub volume: f64,
    /// Stable particle id.
    pub id: u64,
    /// Solver flag bits (`sph_core::frame::flags`).
    pub flags: u32,
    /// Padding, always 0.
    pub reserved: u32,
}

/// One particle's FTLE value at one frame. 48 bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::FtleRecord/1")]
#[repr(C)]
pub struct FtleRecord {
    /// Position of the particle at the evaluated frame (m), padded to 3.
    pub pos: [f64; 3],
    /// FTLE value (1/s); NaN when [`ftle_flags::UNMATCHED`] is set.
    pub ftle: f64,
    /// Stable particle id.
    pub id: u64,
    /// [`ftle_flags`] bits.
    pub flags: u32,
    /// Padding, always 0.
    pub reserved: u32,
}

/// One point of a 3D FTLE ridge surface (`ftle::ridges::extract_surface`)
/// as the recorder writes it on `<FTLE topic>/ridges`: the crest point, the
/// surface's unit normal and the FTLE value there. 56 bytes. Not sent over
/// iceoryx2 (the recorder derives it), but laid out like the records that
/// are, so the same `foxglove.PointCloud` description serves.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("sph_lcs::RidgeSurfaceRecord/1")]
#[repr(C)]
pub struct RidgeSurfaceRecord {
    /// The point on the crest (m).
    pub pos: [f64; 3],
    /// The unit normal of the ridge surface (sign arbitrary).
    pub normal: [f64; 3],
    /// FTLE value (1/s) of the particle the point came from.
    pub ftle: f64,
}

/// The numeric type of a packed field, as `foxglove.PackedElementField.NumericType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum FieldType {
    /// `UINT32` (5).
    U32 = 5,
    /// `FLOAT64` (8).
    F64 = 8,
}

/// A named scalar at a byte offset inside a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PackedField {
    /// Field name as shown in a viewer (`x`, `y`, `z` are the position).
    pub name: &'static str,
    /// Byte offset inside the record.
    pub offset: usize,
    /// Scalar type.
    pub ty: FieldType,
}

pub(crate) const fn f(name: &'static str, offset: usize, ty: FieldType) -> PackedField {
    PackedField { name, offset, ty }
}

/// A record type that travels on a stream; the recorder describes it with [`WireRecord::FIELDS`].
pub trait WireRecord: ZeroCopySend + Copy + Default + core::fmt::Debug + 'static {
    /// Record size in bytes (`point_stride`).
    const STRIDE: usize;
    /// Every scalar the viewer may use, at its byte offset. 64-bit ids are split
    /// into `id_lo`/`id_hi` (PointCloud has no 64-bit integer type).
    const FIELDS: &'static [PackedField];
    /// The record bytes of a received slice.
    fn as_bytes(records: &[Self]) -> &[u8] {
        // SAFETY: records are `#[repr(C)]` plain old data of f64/u64/u32 with
        // explicit padding fields, so every byte is initialised.
        unsafe {
            core::slice::from_raw_parts(
                records.as_ptr().cast::<u8>(),
                core::mem::size_of_val(records),
            )
        }
    }
}

impl WireRecord for ParticleRecord {
    const STRIDE: usize = size_of::<ParticleRecord>();
    const FIELDS: &'static [PackedField] = &[
        f("x", offset_of!(ParticleRecord, pos), FieldType::F64),
        f("y", offset_of!(ParticleRecord, pos) + 8, FieldType::F64),
        f("z", offset_of!(ParticleRecord, pos) + 16, FieldType::F64),
        f("vx", offset_of!(ParticleRecord, vel), FieldType::F64),
        f("vy", offset_of!(ParticleRecord, vel) + 8, FieldType::F64),
        f("vz", offset_of!(ParticleRecord, vel) + 16, FieldType::F64),
        f("ref_x", offset_of!(ParticleRecord, ref_pos), FieldType::F64),
        f(
            "ref_y",
            offset_of!(ParticleRecord, ref_pos) + 8,
            FieldType::F64,
        ),
        f(
            "ref_z",
            offset_of!(ParticleRecord, ref_pos) + 16,
            FieldType::F64,
        ),
        f("rho", offset_of!(ParticleRecord, rho), FieldType::F64),
        f(
            "pressure",
            offset_of!(ParticleRecord, pressure),
            FieldType::F64,
        ),
        f("volume", offset_of!(ParticleRecord, volume), FieldType::F64),
        f("id_lo", offset_of!(ParticleRecord, id), FieldType::U32),
        f("id_hi", offset_of!(ParticleRecord, id) + 4, FieldType::U32),
        f("flags", offset_of!(ParticleRecord, flags), FieldType::U32),
    ];
}

impl WireRecord for FtleRecord {
    const STRIDE: usize = size_of::<FtleRecord>();
    const FIELDS: &'static [PackedField] = &[
        f("x", offset_of!(FtleRecord, pos), FieldType::F64),
        f("y", offset_of!(FtleRecord, pos) + 8, FieldType::F64),
        f("z", offset_of!(FtleRecord, pos) + 16, FieldType::F64),
        f("ftle", offset_of!(FtleRecord, ftle), FieldType::F64),
        f("id_lo", offset_of!(FtleRecord, id), FieldType::U32),
        f("id_hi", offset_of!(FtleRecord, id) + 4, FieldType::U32),
        f("flags", offset_of!(FtleRecord, flags), FieldType::U32),
    ];
}

impl WireRecord for RidgeSurfaceRecord {
    const STRIDE: usize = size_of::<RidgeSurfaceRecord>();
    const FIELDS: &'static [PackedField] = &[
        f("x", offset_of!(RidgeSurfaceRecord, pos), FieldType::F64),
        f("y", offset_of!(RidgeSurfaceRecord, pos) + 8, FieldType::F64),
        f(
            "z",
            offset_of!(RidgeSurfaceRecord, pos) + 16,
            FieldType::F64,
        ),
        f("nx", offset_of!(RidgeSurfaceRecord, normal), FieldType::F64),
        f(
            "ny",
            offset_of!(RidgeSurfaceRecord, normal) + 8,
            FieldType::F64,
        ),
        f(
            "nz",
            offset_of!(RidgeSurfaceRecord, normal) + 16,
            FieldType::F64,
        ),
        f("ftle", offset_of!(RidgeSurfaceRecord, ftle), FieldType::F64),
    ];
}

impl ParticleRecord {
    /// Particle `i` of a frame view (vectors padded to three components).
    #[inline]
    pub fn from_view<V: Vector>(frame: &FrameView<'_, V>, i: usize) -> Self {
        Self {
            pos: frame.pos[i].to_xyz(),
            vel: frame.vel[i].to_xyz(),
            ref_pos: frame.ref_pos[i].to_xyz(),
            rho: frame.rho[i],
            pressure: frame.pressure[i],
            volume: frame.volume[i],
            id: frame.id[i],
            flags: frame.flags[i],
            reserved: 0,
        }
    }

    /// Decode a record slice from raw bytes (as stored in the MCAP file);
    /// `None` when the length is not a multiple of the record size.
    pub fn from_bytes(bytes: &[u8]) -> Option<Vec<Self>> {
        decode(bytes)
    }
}

impl FtleRecord {
    /// Decode a record slice from raw bytes; `None` on a length mismatch.
    pub fn from_bytes(bytes: &[u8]) -> Option<Vec<Self>> {
        decode(bytes)
    }
}

impl RidgeSurfaceRecord {
    /// Decode a record slice from raw bytes; `None` on a length mismatch.
    pub fn from_bytes(bytes: &[u8]) -> Option<Vec<Self>> {
        decode(bytes)
    }
}

fn decode<R: WireRecord>(bytes: &[u8]) -> Option<Vec<R>> {
    #[allow(clippy::manual_is_multiple_of)] // is_multiple_of needs Rust 1.87; MSRV is 1.85
    if bytes.len() % R::STRIDE != 0 {
        return None;
    }
    let n = bytes.len() / R::STRIDE;
    let mut out = vec![R::default(); n];
    // SAFETY: `out` has exactly `bytes.len()` bytes of plain-old-data records;
    // every bit pattern is a valid f64/u64/u32.
    unsafe {
        core::ptr::copy_nonoverlapping(bytes.as_ptr(), out.as_mut_ptr().cast::<u8>(), bytes.len());
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_layouts_are_the_documented_sizes() {
        assert_eq!(size_of::<ParticleRecord>(), 112);
        assert_eq!(size_of::<FtleRecord>(), 48);
        assert_eq!(size_of::<FrameHeader>(), 96);
    }

    #[test]
    fn particle_bytes_round_trip() {
        let r = ParticleRecord {
            pos: [1.0, 2.0, 3.0],
            id: 0x1_0000_0002,
            flags: 5,
            ..Default::default()
        };
        let back = ParticleRecord::from_bytes(ParticleRecord::as_bytes(&[r, r])).unwrap();
        assert_eq!(back, vec![r, r]);
        assert!(ParticleRecord::from_bytes(&[0u8; 5]).is_none());
    }
}
