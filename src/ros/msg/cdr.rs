//! CDR bytes: the encoding DDS uses for these messages.

use ros2_client::dds::rustdds::serialization::{
    deserialize_from_cdr_with_rep_id, to_writer_with_rep_id,
};
use ros2_client::dds::rustdds::RepresentationIdentifier;
use serde::{de::DeserializeOwned, Serialize};

/// A message that could not be encoded or decoded as CDR.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Fewer than the 4 bytes of the encapsulation header.
    #[error("CDR payload of {len} bytes is shorter than its 4-byte encapsulation header")]
    Truncated {
        /// Length of the payload (bytes).
        len: usize,
    },
    /// An encapsulation other than plain CDR (little or big endian).
    #[error("Unsupported CDR encapsulation {0:02x?}")]
    Encapsulation([u8; 2]),
    /// The serde (de)serializer failed: wrong type, truncated data, bad UTF-8, ...
    #[error("CDR {what} failed: {message}")]
    Serde {
        /// `encoding` or `decoding`.
        what: &'static str,
        /// The underlying message.
        message: String,
    },
}

/// Encodes `msg` as DDS sends it: encapsulation header `00 01 00 00` (CDR, little endian), then
/// the CDR body with alignment counted from the body's start.
pub fn to_cdr<M: Serialize>(msg: &M) -> Result<Vec<u8>, CdrError> {
    let rep = RepresentationIdentifier::CDR_LE;
    let mut bytes = Vec::with_capacity(64);
    bytes.extend_from_slice(&rep.to_bytes());
    bytes.extend_from_slice(&[0, 0]); // options: unused
    to_writer_with_rep_id(&mut bytes, msg, rep).map_err(|e| CdrError::Serde {
        what: "encoding",
        message: e.to_string(),
    })?;
    Ok(bytes)
}

/// Decodes a DDS payload (encapsulation header, then CDR little or big endian) into `M`.
///
/// Trailing bytes after the message (the up-to-3 padding bytes DDS writers append) are ignored.
pub fn from_cdr<M: DeserializeOwned>(bytes: &[u8]) -> Result<M, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::Truncated { len: bytes.len() });
    }
    let id = [bytes[0], bytes[1]];
    let rep = RepresentationIdentifier::from_bytes(&id).map_err(|_| CdrError::Encapsulation(id))?;
    if rep != RepresentationIdentifier::CDR_LE && rep != RepresentationIdentifier::CDR_BE {
        return Err(CdrError::Encapsulation(id));
    }
    deserialize_from_cdr_with_rep_id::<M>(&bytes[4..], rep)
        .map(|(m, _)| m)
        .map_err(|e| CdrError::Serde {
            what: "decoding",
            message: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msg::{Header, PoseStamped, Time};

    /// A Header with stamp 1.5 s and frame "map" encodes byte for byte as the CDR spec says:
    /// i32 sec, u32 nanosec, u32 length 4 ("map" + NUL), the bytes.
    #[test]
    fn header_encodes_as_cdr_by_hand() {
        let h = Header {
            stamp: Time {
                sec: 1,
                nanosec: 500_000_000,
            },
            frame_id: "map".into(),
        };
        let bytes = to_cdr(&h).unwrap();
        let mut want = vec![0, 1, 0, 0];
        want.extend_from_slice(&1i32.to_le_bytes());
        want.extend_from_slice(&500_000_000u32.to_le_bytes());
        want.extend_from_slice(&4u32.to_le_bytes());
        want.extend_from_slice(b"map\0");
        assert_eq!(bytes, want);
        assert_eq!(from_cdr::<Header>(&bytes).unwrap(), h);
    }

    /// After a 1-byte string ("" = length 1, NUL) a float64 is padded to offset 8 of the body.
    #[test]
    fn float64_after_short_string_is_aligned_to_8() {
        let p = PoseStamped::default();
        let bytes = to_cdr(&p).unwrap();
        // body: sec(4) nanosec(4) len(4) NUL(1) pad(3) -> position.x at body offset 16.
        assert_eq!(&bytes[4 + 12..4 + 13], &[0]);
        assert_eq!(bytes.len(), 4 + 16 + 7 * 8);
        // The identity quaternion's w is the last float64.
        assert_eq!(&bytes[bytes.len() - 8..], &1.0f64.to_le_bytes());
    }

    #[test]
    fn bad_encapsulation_and_short_payload_are_typed_errors() {
        assert!(matches!(
            from_cdr::<Time>(&[0, 1]),
            Err(CdrError::Truncated { len: 2 })
        ));
        assert!(matches!(
            from_cdr::<Time>(&[0, 0x0a, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]),
            Err(CdrError::Encapsulation(_))
        ));
    }
}
