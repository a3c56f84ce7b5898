//! A small, explicit little-endian byte codec for the messages between ranks.
//!
//! MPI moves bytes; the messages carry grid indices (u64) and per-point outcomes. A hand-written
//! codec keeps `sweep-mpi` free of a serialisation framework and makes a truncated or foreign
//! message a typed [`Error::Wire`] instead of undefined behaviour.

use crate::Error;

/// Values that cross the wire between ranks.
pub trait Wire: Sized {
    /// Append the encoding of `self` to `out`.
    fn encode(&self, out: &mut Vec<u8>);
    /// Decode one value from the front of `input`, advancing it.
    fn decode(input: &mut Reader<'_>) -> Result<Self, Error>;
}

/// A cursor over a received message.
#[derive(Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    /// What the message is, for error messages ("work batch", "results").
    what: &'static str,
}

impl<'a> Reader<'a> {
    /// Read `bytes`, naming the message kind `what` in errors.
    pub fn new(bytes: &'a [u8], what: &'static str) -> Self {
        Self { bytes, what }
    }

    /// Bytes not yet consumed.
    pub fn remaining(&self) -> usize {
        self.bytes.len()
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], Error> {
        if self.bytes.len() < n {
            return Err(Error::Wire {
                message: self.what,
                detail: format!(
                    "truncated while reading {field}: need {n} bytes, have {}",
                    self.bytes.len()
                ),
            });
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }

    /// Read a u8.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, Error> {
        Ok(self.take(1, field)?[0])
    }

    /// Read a little-endian u64.
    pub fn u64(&mut self, field: &'static str) -> Result<u64, Error> {
        let b = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    /// Read an i64.
    pub fn i64(&mut self, field: &'static str) -> Result<i64, Error> {
        Ok(self.u64(field)? as i64)
    }

    /// Read an f64 by its bits (exact round trip, NaN payloads included).
    pub fn f64(&mut self, field: &'static str) -> Result<f64, Error> {
        Ok(f64::from_bits(self.u64(field)?))
    }

    /// Read a length-prefixed UTF-8 string.
    pub fn string(&mut self, field: &'static str) -> Result<String, Error> {
        let n = self.len(field)?;
        let b = self.take(n, field)?;
        String::from_utf8(b.to_vec()).map_err(|_| Error::Wire {
            message: self.what,
            detail: format!("{field} is not UTF-8"),
        })
    }

    /// Read a length prefix, refusing lengths larger than the rest of the message.
    pub fn len(&mut self, field: &'static str) -> Result<usize, Error> {
        let n = self.u64(field)?;
        if n > self.bytes.len() as u64 * 8 + 8 {
            // Every element takes at least one byte (bools, u8) — a length this large cannot be
            // honest; refuse it before allocating.
            return Err(Error::Wire {
                message: self.what,
                detail: format!("{field}: length {n} exceeds the message"),
            });
        }
        Ok(n as usize)
    }

    /// Read an optional value: a presence byte then the value.
    pub fn opt<T>(
        &mut self,
        field: &'static str,
        f: impl FnOnce(&mut Self) -> Result<T, Error>,
    ) -> Result<Option<T>, Error> {
        match self.u8(field)? {
            0 => Ok(None),
            1 => Ok(Some(f(self)?)),
            b => Err(Error::Wire {
                message: self.what,
                detail: format!("{field}: presence byte {b} is neither 0 nor 1"),
            }),
        }
    }

    /// Fail if bytes are left over (a sender/receiver mismatch).
    pub fn finish(self) -> Result<(), Error> {
        if self.bytes.is_empty() {
            Ok(())
        } else {
            Err(Error::Wire {
                message: self.what,
                detail: format!("{} trailing bytes", self.bytes.len()),
            })
        }
    }
}

/// Append a u64.
pub fn put_u64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}

/// Append an f64 by its bits.
pub fn put_f64(out: &mut Vec<u8>, v: f64) {
    put_u64(out, v.to_bits());
}

/// Append an i64.
pub fn put_i64(out: &mut Vec<u8>, v: i64) {
    put_u64(out, v as u64);
}

/// Append a length-prefixed string.
pub fn put_str(out: &mut Vec<u8>, s: &str) {
    put_u64(out, s.len() as u64);
    out.extend_from_slice(s.as_bytes());
}

/// Append an optional value.
pub fn put_opt<T>(out: &mut Vec<u8>, v: Option<&T>, f: impl FnOnce(&mut Vec<u8>, &T)) {
    match v {
        None => out.push(0),
        Some(x) => {
            out.push(1);
            f(out, x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_preserves_bits_and_strings() {
        let mut out = Vec::new();
        put_u64(&mut out, u64::MAX - 3);
        put_f64(&mut out, -0.0);
        put_f64(&mut out, 0.1 + 0.2);
        put_str(&mut out, "point é");
        put_opt(&mut out, Some(&2.5f64), |o, v| put_f64(o, *v));
        put_opt::<f64>(&mut out, None, |o, v| put_f64(o, *v));
        put_i64(&mut out, -7);
        let mut r = Reader::new(&out, "test");
        assert_eq!(r.u64("a").unwrap(), u64::MAX - 3);
        let z = r.f64("b").unwrap();
        assert_eq!(z.to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.f64("c").unwrap(), 0.1 + 0.2);
        assert_eq!(r.string("d").unwrap(), "point é");
        assert_eq!(r.opt("e", |r| r.f64("e")).unwrap(), Some(2.5));
        assert_eq!(r.opt("f", |r| r.f64("f")).unwrap(), None);
        assert_eq!(r.i64("g").unwrap(), -7);
        r.finish().unwrap();
    }

    #[test]
    fn truncated_and_trailing_messages_are_typed_errors() {
        let mut out = Vec::new();
        put_str(&mut out, "abcdef");
        let short = &out[..out.len() - 2];
        let err = Reader::new(short, "results").string("error").unwrap_err();
        assert!(err.to_string().contains("results"), "{err}");
        assert!(err.to_string().contains("error"), "{err}");

        let mut r = Reader::new(&out, "work batch");
        r.u64("n").unwrap();
        assert!(r
            .finish()
            .unwrap_err()
            .to_string()
            .contains("6 trailing bytes"));

        // A length prefix larger than the message must not allocate.
        let mut huge = Vec::new();
        put_u64(&mut huge, u64::MAX);
        assert!(Reader::new(&huge, "results").len("count").is_err());

        let bad_presence = [7u8];
        assert!(Reader::new(&bad_presence, "results")
            .opt("mu", |r| r.f64("mu"))
            .is_err());
    }
}
