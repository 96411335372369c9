//! The IIO buffer's scan format: a channel's `*_type` string, the scan layout that the
//! enabled channels' `_index` order and natural alignment give, and the decoding of one scan.
//!
//! The kernel writes `*_type` as `[be|le]:[s|u]BITS/STORAGE[Xrepeat]>>SHIFT`
//! (`drivers/iio/industrialio-buffer.c`, `iio_show_fixed_type`), and lays a scan out as
//! `iio_compute_scan_bytes` does: each enabled channel in `_index` order at the next offset
//! that is a multiple of its own size (storage bytes × repeat), the whole scan padded to a
//! multiple of the largest channel's size.

use std::fmt;
use std::str::FromStr;

/// One channel's `*_type`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScanType {
    pub big_endian: bool,
    pub signed: bool,
    /// Bits that carry the value (after the shift).
    pub realbits: u8,
    /// Bits the value occupies in the scan: 8, 16, 32 or 64.
    pub storagebits: u8,
    /// Elements of this channel in a scan (1 unless the type says `X<repeat>`).
    pub repeat: u8,
    /// Right shift applied to the stored word before masking to `realbits`.
    pub shift: u8,
}

impl ScanType {
    /// Bytes the channel takes in a scan (and its alignment).
    pub fn bytes(&self) -> usize {
        self.storagebits as usize / 8 * self.repeat.max(1) as usize
    }

    /// The first element's value from the channel's bytes in a scan.
    pub fn decode(&self, b: &[u8]) -> i64 {
        let n = self.storagebits as usize / 8;
        let mut w: u64 = 0;
        for i in 0..n {
            let byte = if self.big_endian { b[i] } else { b[n - 1 - i] };
            w = (w << 8) | byte as u64;
        }
        w >>= self.shift;
        let bits = self.realbits as u32;
        if bits < 64 {
            w &= (1u64 << bits) - 1;
            if self.signed && w & (1u64 << (bits - 1)) != 0 {
                return (w | !((1u64 << bits) - 1)) as i64;
            }
        }
        w as i64
    }

    /// The inverse of [`decode`](Self::decode) for one element, for test writers and fake
    /// devices: `v` stored with this type's endianness, shift and width.
    pub fn encode(&self, v: i64, out: &mut [u8]) {
        let n = self.storagebits as usize / 8;
        let bits = self.realbits as u32;
        let mask = if bits < 64 {
            (1u64 << bits) - 1
        } else {
            u64::MAX
        };
        let w = ((v as u64) & mask) << self.shift;
        for i in 0..n {
            let byte = (w >> (8 * i)) as u8;
            if self.big_endian {
                out[n - 1 - i] = byte;
            } else {
                out[i] = byte;
            }
        }
    }
}

impl FromStr for ScanType {
    type Err = String;

    /// `le:s16/16>>0`, `be:u12/16>>4`, `le:s64/64>>0`, `le:s16/16X3>>0`.
    fn from_str(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let bad = |why: &str| {
            format!(
                "`{t}` is not an IIO scan type ([be|le]:[s|u]BITS/STORAGE[Xrepeat]>>SHIFT): {why}"
            )
        };
        let (endian, rest) = t.split_once(':').ok_or_else(|| bad("no `:`"))?;
        let big_endian = match endian {
            "be" => true,
            "le" => false,
            _ => return Err(bad("endianness must be `be` or `le`")),
        };
        let mut chars = rest.chars();
        let signed = match chars.next() {
            Some('s') => true,
            Some('u') => false,
            _ => return Err(bad("sign must be `s` or `u`")),
        };
        let rest = chars.as_str();
        let (bits, rest) = rest.split_once('/').ok_or_else(|| bad("no `/`"))?;
        let (storage_rep, shift) = rest.split_once(">>").ok_or_else(|| bad("no `>>`"))?;
        let (storage, repeat) = match storage_rep.split_once('X') {
            Some((s, r)) => (s, r),
            None => (storage_rep, "1"),
        };
        let num = |s: &str, what: &str| -> Result<u8, String> {
            s.parse::<u8>()
                .map_err(|_| bad(&format!("{what} `{s}` is not a number")))
        };
        let (realbits, storagebits) = (num(bits, "bits")?, num(storage, "storage bits")?);
        let (repeat, shift) = (num(repeat, "repeat")?, num(shift, "shift")?);
        if ![8, 16, 32, 64].contains(&storagebits) {
            return Err(bad("storage bits must be 8, 16, 32 or 64"));
        }
        if realbits == 0 || realbits as u32 + shift as u32 > storagebits as u32 {
            return Err(bad("bits + shift must be in 1..=storage bits"));
        }
        if repeat == 0 {
            return Err(bad("repeat must be at least 1"));
        }
        Ok(ScanType {
            big_endian,
            signed,
            realbits,
            storagebits,
            repeat,
            shift,
        })
    }
}

impl fmt::Display for ScanType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let e = if self.big_endian { "be" } else { "le" };
        let s = if self.signed { 's' } else { 'u' };
        write!(f, "{e}:{s}{}/{}", self.realbits, self.storagebits)?;
        if self.repeat > 1 {
            write!(f, "X{}", self.repeat)?;
        }
        write!(f, ">>{}", self.shift)
    }
}

/// Where each enabled channel sits in a scan, and the scan's size.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Byte offset of each channel given to [`Layout::new`], in the order given.
    pub offsets: Vec<usize>,
    /// Bytes per scan.
    pub scan_bytes: usize,
}

impl Layout {
    /// The layout of the enabled channels `(index, type)` (any order).
    pub fn new(channels: &[(u32, ScanType)]) -> Layout {
        let mut order: Vec<usize> = (0..channels.len()).collect();
        order.sort_by_key(|&i| channels[i].0);
        let mut offsets = vec![0; channels.len()];
        let (mut at, mut largest) = (0usize, 1usize);
        for i in order {
            let n = channels[i].1.bytes();
            largest = largest.max(n);
            at = at.div_ceil(n) * n;
            offsets[i] = at;
            at += n;
        }
        Layout {
            offsets,
            scan_bytes: at.div_ceil(largest) * largest,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_string_the_drivers_use_parses_and_prints_back() {
        for t in [
            "be:s16/16>>0",
            "le:s16/16>>0",
            "le:s64/64>>0",
            "be:u12/16>>4",
            "le:s24/32>>8",
            "le:s16/16X3>>0",
        ] {
            let st: ScanType = t.parse().unwrap();
            assert_eq!(st.to_string(), t);
        }
    }

    #[test]
    fn a_malformed_type_names_what_is_wrong() {
        for (t, why) in [
            ("xe:s16/16>>0", "endianness"),
            ("le:q16/16>>0", "sign"),
            ("le:s16>>0", "`/`"),
            ("le:s16/16", "`>>`"),
            ("le:s16/24>>0", "storage bits"),
            ("le:s17/16>>0", "bits + shift"),
            ("le:s12/16>>8", "bits + shift"),
            ("le:sab/16>>0", "not a number"),
        ] {
            let e = t.parse::<ScanType>().unwrap_err();
            assert!(e.contains(why), "{t}: {e}");
        }
    }

    #[test]
    fn values_decode_with_sign_shift_and_endianness() {
        let be: ScanType = "be:s16/16>>0".parse().unwrap();
        assert_eq!(be.decode(&[0xff, 0xfe]), -2);
        assert_eq!(be.decode(&[0x12, 0x34]), 0x1234);
        let le: ScanType = "le:s16/16>>0".parse().unwrap();
        assert_eq!(le.decode(&[0x34, 0x12]), 0x1234);
        let sh: ScanType = "be:s12/16>>4".parse().unwrap();
        // -1 in 12 bits, shifted left by 4, low nibble garbage
        assert_eq!(sh.decode(&[0xff, 0xf7]), -1);
        let u: ScanType = "le:u12/16>>4".parse().unwrap();
        assert_eq!(u.decode(&[0xf7, 0xff]), 0xfff);
        let ts: ScanType = "le:s64/64>>0".parse().unwrap();
        let t = 1_234_567_890_123_456_789i64;
        assert_eq!(ts.decode(&t.to_le_bytes()), t);
    }

    #[test]
    fn encode_inverts_decode_over_the_whole_range() {
        for t in [
            "be:s16/16>>0",
            "le:s16/16>>0",
            "be:s12/16>>4",
            "le:s24/32>>8",
        ] {
            let st: ScanType = t.parse().unwrap();
            let lim = 1i64 << (st.realbits - 1);
            for v in [-lim, -lim + 1, -1, 0, 1, 1234, lim - 1] {
                let mut b = [0u8; 8];
                st.encode(v, &mut b);
                assert_eq!(st.decode(&b), v, "{t} {v}");
            }
        }
    }

    #[test]
    fn the_layout_aligns_each_channel_to_its_size_in_index_order() {
        let s16: ScanType = "be:s16/16>>0".parse().unwrap();
        let s64: ScanType = "le:s64/64>>0".parse().unwrap();
        // x, y, z, timestamp: 6 bytes, padded to 8 for the timestamp, 16 in all
        let l = Layout::new(&[(0, s16), (1, s16), (2, s16), (4, s64)]);
        assert_eq!(l.offsets, vec![0, 2, 4, 8]);
        assert_eq!(l.scan_bytes, 16);
        // given out of order: offsets follow the index
        let l = Layout::new(&[(4, s64), (2, s16), (0, s16), (1, s16), (3, s16)]);
        assert_eq!(l.offsets, vec![8, 4, 0, 2, 6]);
        // MPU-6050 with accel, gyro and timestamp: 12 bytes, timestamp at 16, 24 in all
        let l = Layout::new(&[
            (0, s16),
            (1, s16),
            (2, s16),
            (4, s16),
            (5, s16),
            (6, s16),
            (7, s64),
        ]);
        assert_eq!(l.offsets, vec![0, 2, 4, 6, 8, 10, 16]);
        assert_eq!(l.scan_bytes, 24);
        // no timestamp: 6 bytes, no padding beyond the largest (2)
        let l = Layout::new(&[(0, s16), (1, s16), (2, s16)]);
        assert_eq!(l.scan_bytes, 6);
    }
}
