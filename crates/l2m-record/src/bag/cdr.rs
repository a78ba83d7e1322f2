//! A reader of OMG CDR (XCDR1, plain), the wire format of ROS 2 messages as
//! rosbag2 stores them in MCAP (`message_encoding` `cdr`): a 4-byte
//! encapsulation header (`00 01` little-endian, `00 00` big-endian), then
//! the fields in order, each primitive aligned to its size counted from the
//! end of the header; strings and sequences are a `u32` count first
//! (strings count their terminating NUL).

/// Why a CDR payload could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CdrError(pub String);

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A cursor over one CDR payload.
pub struct Cdr<'a> {
    buf: &'a [u8],
    /// Position in `buf` (the header included).
    pos: usize,
    little: bool,
}

/// Where the fields start: alignment counts from here.
const ORIGIN: usize = 4;

impl<'a> Cdr<'a> {
    /// Reads the encapsulation header.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        let Some(head) = buf.get(..ORIGIN) else {
            return Err(CdrError(format!(
                "the payload is {} bytes long, shorter than the 4-byte CDR header",
                buf.len()
            )));
        };
        let little = match (head[0], head[1]) {
            (0, 1) => true,
            (0, 0) => false,
            (a, b) => {
                return Err(CdrError(format!(
                    "unsupported CDR encapsulation {a:02x} {b:02x} (expected 00 01, plain \
                     little-endian CDR, or 00 00, big-endian, as rosbag2 writes)"
                )));
            }
        };
        Ok(Self {
            buf,
            pos: ORIGIN,
            little,
        })
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        let Some(end) = end else {
            return Err(CdrError(format!(
                "the payload ends inside {what} (needs {n} bytes at offset {}, has {})",
                self.pos,
                self.buf.len()
            )));
        };
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn align(&mut self, n: usize) {
        let rel = self.pos - ORIGIN;
        self.pos += (n - rel % n) % n;
    }

    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N], CdrError> {
        self.align(N);
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.little != cfg!(target_endian = "little") {
            a.reverse();
        }
        Ok(a)
    }

    /// An unsigned byte (`uint8`, `bool`, `char`).
    pub fn u8(&mut self, what: &str) -> Result<u8, CdrError> {
        Ok(self.take(1, what)?[0])
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, CdrError> {
        Ok(u32::from_ne_bytes(self.fixed(what)?))
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, CdrError> {
        Ok(i32::from_ne_bytes(self.fixed(what)?))
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, CdrError> {
        Ok(f64::from_ne_bytes(self.fixed(what)?))
    }

    /// `N` consecutive `float64`s (a fixed-size array).
    pub fn f64s<const N: usize>(&mut self, what: &str) -> Result<[f64; N], CdrError> {
        let mut a = [0.0; N];
        for x in &mut a {
            *x = self.f64(what)?;
        }
        Ok(a)
    }

    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, what: &str) -> Result<Vec<f64>, CdrError> {
        let n = self.u32(what)? as usize;
        if n > (self.buf.len() - self.pos) / 8 + 1 {
            return Err(CdrError(format!(
                "{what} claims {n} values, more than the payload holds"
            )));
        }
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// A `string` (UTF-8, NUL-terminated on the wire).
    pub fn string(&mut self, what: &str) -> Result<String, CdrError> {
        let n = self.u32(what)? as usize;
        let s = self.take(n, what)?;
        let s = s.strip_suffix(&[0]).unwrap_or(s);
        String::from_utf8(s.to_vec()).map_err(|_| CdrError(format!("{what} is not UTF-8")))
    }

    /// A `uint8[]` sequence, borrowed.
    pub fn bytes(&mut self, what: &str) -> Result<&'a [u8], CdrError> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
}

/// A CDR writer of the same layout (little-endian), for tests and tools
/// that make ROS 2 messages; the bytes are `.0`.
#[derive(Clone, Debug)]
pub struct CdrWriter(pub Vec<u8>);

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

#[allow(missing_docs)]
impl CdrWriter {
    /// An empty little-endian payload (the header only).
    pub fn new() -> Self {
        Self(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - ORIGIN).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
        self
    }
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_align_from_the_end_of_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7)
            .f64(1.5)
            .string("map")
            .u32(9)
            .bytes(&[1, 2, 3])
            .f64(-2.0);
        // 1 byte, 7 bytes of padding, then the float.
        assert_eq!(w.0.len(), 4 + 8 + 8 + 4 + 4 + 4 + 4 + 3 + 5 + 8);
        let mut r = Cdr::new(&w.0).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.5);
        assert_eq!(r.string("c").unwrap(), "map");
        assert_eq!(r.u32("d").unwrap(), 9);
        assert_eq!(r.bytes("e").unwrap(), &[1, 2, 3]);
        assert_eq!(r.f64("f").unwrap(), -2.0);
        let e = r.u32("g").unwrap_err();
        assert!(e.0.contains("ends inside g"), "{e}");
    }

    #[test]
    fn big_endian_payloads_read_and_others_are_refused() {
        let mut be = vec![0, 0, 0, 0];
        be.extend_from_slice(&0x0102_0304u32.to_be_bytes());
        assert_eq!(Cdr::new(&be).unwrap().u32("x").unwrap(), 0x0102_0304);
        assert!(Cdr::new(&[0, 7, 0, 0]).is_err());
        assert!(Cdr::new(&[0, 1]).is_err());
        // A count past the end is an error, not an allocation.
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        assert!(Cdr::new(&w.0).unwrap().f64_seq("d").is_err());
        assert!(Cdr::new(&w.0).unwrap().bytes("data").is_err());
    }
}
