//! Large sequences in blocks.
//!
//! The CDR serializer (cdr-encoding, which RustDDS and so every publisher of ros2-client uses)
//! writes a sequence one element at a time: an alignment check and a write call per cell, which
//! for the 32 beliefs of a 400 x 400 field costs more than filling them. The two writers below
//! give it the same bytes in a few large writes. `tests/cdr_roundtrip.rs` checks them against
//! the element-by-element encoding for every alignment.

use ros2_client::dds::rustdds::serialization::to_writer_with_rep_id;
use ros2_client::dds::rustdds::RepresentationIdentifier;
use serde::ser::{SerializeStruct, SerializeTuple};
use serde::{Serialize, Serializer};

use super::Float32MultiArray;

/// Writes an `int8[]` as one block.
///
/// CDR encodes an octet sequence and serde's byte string alike: a `u32` element count aligned
/// to 4, then one byte per element with no padding; `serialize_bytes` writes the bytes with one
/// copy. (Deserialising reads it back as the plain sequence it is.)
pub(super) fn serialize_int8_sequence<S: Serializer>(
    data: &[i8],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    // SAFETY: i8 and u8 have the same size and alignment, and every bit pattern is valid for both.
    let bytes = unsafe { std::slice::from_raw_parts(data.as_ptr().cast::<u8>(), data.len()) };
    serializer.serialize_bytes(bytes)
}

/// A `float32[]` whose element count starts at body offset `count_at`, written four floats per
/// `u128` where that is aligned.
///
/// serde has no block write without a length prefix, and `serialize_bytes` would write the byte
/// count, not the element count. So the sequence is a tuple (CDR writes no prefix for those) of
/// its `u32` count, single floats up to the first 16-byte boundary, then `u128`s of four floats
/// (CDR aligns a `u128` to 16, so none of them gets padding), then the last floats singly. A
/// `u128` holds its floats' bits little-endian first, so it is their bytes only in CDR little
/// endian, which is what DDS publishers and [`to_cdr`](super::to_cdr) write. `count_at` must be exact: an
/// aligned `u128` would get padding anywhere else.
struct Float32Sequence<'a> {
    data: &'a [f32],
    count_at: usize,
}

impl Serialize for Float32Sequence<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // The count is aligned to 4 and so is every float after it.
        let first = self.count_at.next_multiple_of(4) + 4;
        let singles = ((first.next_multiple_of(16) - first) / 4).min(self.data.len());
        let (head, rest) = self.data.split_at(singles);
        let (blocks, tail) = rest.split_at(rest.len() / 4 * 4);
        let count = u32::try_from(self.data.len()).map_err(serde::ser::Error::custom)?;
        let mut seq = serializer.serialize_tuple(1 + head.len() + blocks.len() / 4 + tail.len())?;
        seq.serialize_element(&count)?;
        for x in head {
            seq.serialize_element(x)?;
        }
        for block in blocks.chunks_exact(4) {
            let bits = block
                .iter()
                .rev()
                .fold(0u128, |acc, x| (acc << 32) | u128::from(x.to_bits()));
            seq.serialize_element(&bits)?;
        }
        for x in tail {
            seq.serialize_element(x)?;
        }
        seq.end()
    }
}

impl Serialize for Float32MultiArray {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        // The message starts at body offset 0, so `data` starts where the layout's own CDR
        // encoding ends; measured by encoding it, not by re-deriving CDR's rules.
        let mut layout_len = ByteCount(0);
        to_writer_with_rep_id(
            &mut layout_len,
            &self.layout,
            RepresentationIdentifier::CDR_LE,
        )
        .map_err(serde::ser::Error::custom)?;
        let mut msg = serializer.serialize_struct("Float32MultiArray", 2)?;
        msg.serialize_field("layout", &self.layout)?;
        msg.serialize_field(
            "data",
            &Float32Sequence {
                data: &self.data,
                count_at: layout_len.0,
            },
        )?;
        msg.end()
    }
}

/// An `io::Write` that only counts the bytes written to it.
struct ByteCount(usize);

impl std::io::Write for ByteCount {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len();
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
