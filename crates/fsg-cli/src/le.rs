//! The little-endian encoding of the records a run keeps on disk (`crate::spill`,
//! `crate::scan_log`): integers as their bytes, floats as their bits, so that what is read back
//! is bit-identical to what was written.

use std::io::{self, Read};

use fsg_core::Pose2;

pub fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

pub fn put_u64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}

pub fn put_f32(out: &mut Vec<u8>, v: f32) {
    put_u32(out, v.to_bits());
}

pub fn put_f64(out: &mut Vec<u8>, v: f64) {
    put_u64(out, v.to_bits());
}

/// `x`, `y`, `phi`.
pub fn put_pose(out: &mut Vec<u8>, p: &Pose2) {
    put_f64(out, p.x);
    put_f64(out, p.y);
    put_f64(out, p.phi);
}

/// The next `N` bytes.
pub fn get<const N: usize>(r: &mut impl Read) -> io::Result<[u8; N]> {
    let mut b = [0u8; N];
    r.read_exact(&mut b)?;
    Ok(b)
}

pub fn get_u32(r: &mut impl Read) -> io::Result<u32> {
    Ok(u32::from_le_bytes(get(r)?))
}

pub fn get_u64(r: &mut impl Read) -> io::Result<u64> {
    Ok(u64::from_le_bytes(get(r)?))
}

pub fn get_f32(r: &mut impl Read) -> io::Result<f32> {
    Ok(f32::from_bits(get_u32(r)?))
}

pub fn get_f64(r: &mut impl Read) -> io::Result<f64> {
    Ok(f64::from_bits(get_u64(r)?))
}

/// A pose written by [`put_pose`].
pub fn get_pose(r: &mut impl Read) -> io::Result<Pose2> {
    Ok(Pose2::new(get_f64(r)?, get_f64(r)?, get_f64(r)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_read_back_to_the_bit() {
        let pose = Pose2::new(-0.0, f64::MIN_POSITIVE, std::f64::consts::PI);
        let mut b = Vec::new();
        put_u32(&mut b, 0xdead_beef);
        put_u64(&mut b, u64::MAX - 1);
        put_f32(&mut b, f32::NAN);
        put_f64(&mut b, -1.5e-300);
        put_pose(&mut b, &pose);
        assert_eq!(b.len(), 4 + 8 + 4 + 8 + 24);
        assert_eq!(b[..4], [0xef, 0xbe, 0xad, 0xde], "little-endian");
        let r = &mut &b[..];
        assert_eq!(get_u32(r).unwrap(), 0xdead_beef);
        assert_eq!(get_u64(r).unwrap(), u64::MAX - 1);
        assert_eq!(get_f32(r).unwrap().to_bits(), f32::NAN.to_bits());
        assert_eq!(get_f64(r).unwrap().to_bits(), (-1.5e-300f64).to_bits());
        let p = get_pose(r).unwrap();
        assert_eq!(
            [p.x, p.y, p.phi].map(f64::to_bits),
            [pose.x, pose.y, pose.phi].map(f64::to_bits)
        );
        assert!(get::<1>(r).is_err(), "nothing left");
    }
}
