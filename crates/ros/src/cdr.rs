//! The OMG CDR encoding ROS 2 serialises messages in (XCDR1, as Fast DDS and Cyclone DDS write
//! it): a 4-byte encapsulation header, then fields aligned to their own size, counted from the
//! end of that header.

/// Reads CDR fields in order.
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

/// Why a message could not be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CdrError {
    /// When the message ends before a field (or the encapsulation header) is complete.
    Truncated {
        /// The field being read, as the decoder names it (`header.stamp.sec`, ...).
        field: &'static str,
        /// The message's length in bytes, header included: where it ended.
        at: usize,
    },
    /// When the encapsulation id is not plain CDR (`00 00` big-endian, `00 01` little-endian),
    /// e.g. XCDR2 or parameter-list CDR; holds the id's two bytes.
    Encapsulation([u8; 2]),
    /// When a string is not NUL-terminated, not UTF-8, or its length overflows.
    BadString,
}

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CdrError::Truncated { field, at } => {
                write!(f, "message ends at byte {at}, before its field '{field}'")
            }
            CdrError::Encapsulation(id) => write!(
                f,
                "encapsulation {:02x}{:02x} is not plain CDR (0000 or 0001): only XCDR1 \
                 little- or big-endian is read",
                id[0], id[1]
            ),
            CdrError::BadString => write!(f, "a string is not NUL-terminated UTF-8"),
        }
    }
}

impl<'a> CdrReader<'a> {
    /// A reader past the encapsulation header of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        if bytes.len() < 4 {
            return Err(CdrError::Truncated {
                field: "encapsulation header",
                at: bytes.len(),
            });
        }
        let little = match [bytes[0], bytes[1]] {
            [0, 0] => false,
            [0, 1] => true,
            other => return Err(CdrError::Encapsulation(other)),
        };
        Ok(Self {
            data: &bytes[4..],
            pos: 0,
            little,
        })
    }

    fn take<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        self.pos = self.pos.div_ceil(N) * N;
        let end = self.pos + N;
        let bytes: [u8; N] = self
            .data
            .get(self.pos..end)
            .and_then(|s| s.try_into().ok())
            .ok_or(CdrError::Truncated {
                field,
                at: self.data.len() + 4,
            })?;
        self.pos = end;
        Ok(if self.little {
            bytes
        } else {
            let mut b = bytes;
            b.reverse();
            b
        })
    }

    /// A `uint8` (also `bool`, `byte`, `char`), unaligned; `field` names it in errors.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take::<1>(field)?[0])
    }

    /// An `int8`, unaligned; `field` names it in errors.
    pub fn i8(&mut self, field: &'static str) -> Result<i8, CdrError> {
        Ok(self.take::<1>(field)?[0] as i8)
    }

    /// A `uint16`, 2-byte aligned; `field` names it in errors.
    pub fn u16(&mut self, field: &'static str) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.take(field)?))
    }

    /// A `uint32`, 4-byte aligned; `field` names it in errors.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take(field)?))
    }

    /// An `int32`, 4-byte aligned; `field` names it in errors.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.take(field)?))
    }

    /// A `float32`, 4-byte aligned; `field` names it in errors.
    pub fn f32(&mut self, field: &'static str) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.take(field)?))
    }

    /// A `float64`, 8-byte aligned; `field` names it in errors.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take(field)?))
    }

    /// A string: its length with the NUL, the bytes, the NUL.
    pub fn string(&mut self, field: &'static str) -> Result<&'a str, CdrError> {
        let n = self.u32(field)? as usize;
        let end = self.pos.checked_add(n).ok_or(CdrError::BadString)?;
        let bytes = self.data.get(self.pos..end).ok_or(CdrError::Truncated {
            field,
            at: self.data.len() + 4,
        })?;
        self.pos = end;
        match bytes.split_last() {
            Some((0, text)) => std::str::from_utf8(text).map_err(|_| CdrError::BadString),
            None => Ok(""),
            Some(_) => Err(CdrError::BadString),
        }
    }
}

/// Writes little-endian CDR, as ROS 2 publishes it.
pub struct CdrWriter {
    out: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A message holding only the little-endian encapsulation header (`00 01 00 00`).
    pub fn new() -> Self {
        Self {
            out: vec![0, 1, 0, 0],
        }
    }

    fn align(&mut self, n: usize) {
        let body = self.out.len() - 4;
        self.out.resize(4 + body.div_ceil(n) * n, 0);
    }

    /// A `uint8` (or `bool`, `byte`), unaligned.
    pub fn u8(&mut self, v: u8) {
        self.out.push(v);
    }

    /// A `float32`, 4-byte aligned.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint32`, 4-byte aligned (also a sequence's length).
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`, 4-byte aligned.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`, 8-byte aligned.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A string: its length with the NUL (`uint32`), the UTF-8 bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    /// The message's bytes, encapsulation header included, as a bag or a topic carries them.
    pub fn finish(self) -> Vec<u8> {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_align_to_their_size_after_the_header() {
        let mut w = CdrWriter::new();
        w.i32(-3);
        w.string("ab");
        w.f64(1.5);
        let bytes = w.finish();
        // 4 header + 4 int + 4 len + 3 "ab\0" = 15, padded to 16 (body offset 12 -> 16).
        assert_eq!(bytes.len(), 4 + 16 + 8);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.i32("a").unwrap(), -3);
        assert_eq!(r.string("b").unwrap(), "ab");
        assert_eq!(r.f64("c").unwrap(), 1.5);
        assert!(matches!(r.u8("d"), Err(CdrError::Truncated { .. })));
    }

    #[test]
    fn big_endian_reads_too_and_unknown_encapsulations_do_not() {
        let mut bytes = vec![0, 0, 0, 0];
        bytes.extend_from_slice(&7u32.to_be_bytes());
        assert_eq!(CdrReader::new(&bytes).unwrap().u32("x").unwrap(), 7);
        assert_eq!(
            CdrReader::new(&[0, 7, 0, 0]).err(),
            Some(CdrError::Encapsulation([0, 7]))
        );
    }
}
