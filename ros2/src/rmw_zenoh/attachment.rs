//! The attachment rmw_zenoh puts on every publication, query and reply, and the entity GIDs
//! it carries.
//!
//! Layout (rmw_zenoh_cpp `attachment_helpers.cpp`: a `zenoh::ext::Serializer` fed the
//! sequence number, the source timestamp and the GID, in that order; zenoh-cpp's
//! `ext/serialization.hxx` writes integers little endian and a `std::array` as a sequence,
//! its length first as a LEB128 varint), 33 bytes:
//!
//! | bytes  | field                                            |
//! |--------|--------------------------------------------------|
//! | 0..8   | sequence number, `i64` little endian             |
//! | 8..16  | source timestamp, ns since the Unix epoch, `i64` |
//! | 16     | `0x10`: the varint length (16) of the GID        |
//! | 17..33 | the source GID, 16 bytes                         |
//!
//! A reply carries the request's sequence number and the client's GID.

/// The length of an attachment.
pub const ATTACHMENT_LEN: usize = 33;

/// The length of a GID (`RMW_GID_STORAGE_SIZE`).
pub const GID_LEN: usize = 16;

/// An rmw_zenoh attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Attachment {
    /// The sender's sequence number (per publisher or client, from 1).
    pub sequence_number: i64,
    /// When the sender sent it, ns since the Unix epoch.
    pub source_timestamp: i64,
    /// The sender's GID (a reply: the client's), see [`gid`].
    pub gid: [u8; GID_LEN],
}

/// Why bytes are not an attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AttachmentError {
    /// The bytes end before the GID does.
    #[error("an attachment of {0} bytes, short of its {ATTACHMENT_LEN}")]
    TooShort(usize),
    /// The GID's length is not 16.
    #[error("an attachment GID of length {0}, not {GID_LEN}")]
    GidLength(u64),
    /// The GID's length is not a valid varint.
    #[error("an attachment GID length that is not a varint")]
    BadVarint,
}

impl Attachment {
    /// The 33 bytes of the attachment.
    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        out[0..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp.to_le_bytes());
        out[16] = GID_LEN as u8;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// The attachment in `bytes`. The GID's length may be any varint encoding of 16; bytes
    /// after the GID are ignored, as rmw_zenoh's deserializer (which reads the three fields
    /// and stops) ignores them.
    pub fn decode(bytes: &[u8]) -> Result<Self, AttachmentError> {
        let short = AttachmentError::TooShort(bytes.len());
        let int = |at: usize| -> Result<i64, AttachmentError> {
            let b = bytes.get(at..at + 8).ok_or(short)?;
            Ok(i64::from_le_bytes(b.try_into().expect("8 bytes")))
        };
        let sequence_number = int(0)?;
        let source_timestamp = int(8)?;
        // LEB128: 7 bits a byte, low first, the high bit saying another byte follows.
        let (mut len, mut at, mut shift) = (0u64, 16usize, 0u32);
        loop {
            let b = *bytes.get(at).ok_or(short)?;
            at += 1;
            if shift >= 64 || (shift == 63 && b > 1) {
                return Err(AttachmentError::BadVarint);
            }
            len |= u64::from(b & 0x7f) << shift;
            shift += 7;
            if b & 0x80 == 0 {
                break;
            }
        }
        if len != GID_LEN as u64 {
            return Err(AttachmentError::GidLength(len));
        }
        let gid = bytes.get(at..at + GID_LEN).ok_or(short)?;
        Ok(Attachment {
            sequence_number,
            source_timestamp,
            gid: gid.try_into().expect("16 bytes"),
        })
    }
}

/// The GID rmw_zenoh gives an entity: the XXH3-128 hash (seed 0, default secret) of its
/// liveliness token's key (`keys::node_token`, `keys::entity_token`), as bytes.
///
/// Byte order: rmw_zenoh_cpp's `Entity` constructor (`liveliness_utils.cpp`) hashes the key
/// with its `simplified_XXH3_128bits` (xxHash's portable XXH3-128, cut down) and `memcpy`s
/// the result's `low64` into bytes 0..8 and `high64` into bytes 8..16, in the host's order:
/// little endian on every platform ROS 2 runs on. That is `u128::to_le_bytes` of the hash
/// (ros2-client's `zenoh_backend/gid.rs` reads it the same way).
pub fn gid(token_key: &str) -> [u8; GID_LEN] {
    xxhash_rust::xxh3::xxh3_128(token_key.as_bytes()).to_le_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout() {
        let a = Attachment {
            sequence_number: 7,
            source_timestamp: 0x0102_0304_0506_0708,
            gid: core::array::from_fn(|i| 0xa0 + i as u8),
        };
        let bytes = a.encode();
        let mut expected = vec![7, 0, 0, 0, 0, 0, 0, 0, 8, 7, 6, 5, 4, 3, 2, 1, 0x10];
        expected.extend(0xa0..0xb0u8);
        assert_eq!(bytes.as_slice(), expected.as_slice());
        assert_eq!(Attachment::decode(&bytes), Ok(a));
        let neg = Attachment {
            sequence_number: -1,
            source_timestamp: i64::MIN,
            gid: [0; 16],
        };
        assert_eq!(Attachment::decode(&neg.encode()), Ok(neg));
    }

    #[test]
    fn refuses_malformed_attachments() {
        let a = Attachment {
            sequence_number: 1,
            source_timestamp: 2,
            gid: [9; 16],
        };
        let bytes = a.encode();
        for n in [0, 8, 16, 17, 32] {
            assert_eq!(
                Attachment::decode(&bytes[..n]),
                Err(AttachmentError::TooShort(n))
            );
        }
        let mut wrong = bytes;
        wrong[16] = 15;
        assert_eq!(
            Attachment::decode(&wrong),
            Err(AttachmentError::GidLength(15))
        );
        let mut overlong = bytes.to_vec();
        overlong.splice(16..17, [0xff; 11]);
        assert_eq!(
            Attachment::decode(&overlong),
            Err(AttachmentError::BadVarint)
        );
        // A longer encoding of 16 is still 16; trailing bytes are ignored.
        let mut padded = bytes.to_vec();
        padded.splice(16..17, [0x90, 0x00]);
        padded.push(0xee);
        assert_eq!(Attachment::decode(&padded), Ok(a));
    }

    #[test]
    fn gids_are_xxh3_128_little_endian() {
        // xxHash's reference value: XXH3_128bits("") = { low64 6001c324468d497f,
        // high64 99aa06d3014798d8 }.
        let empty = gid("");
        assert_eq!(empty[..8], 0x6001_c324_468d_497fu64.to_le_bytes());
        assert_eq!(empty[8..], 0x99aa_06d3_0147_98d8u64.to_le_bytes());
        // `printf '%s' KEY | xxhsum -H2` (xxHash 0.8.1's command line, which prints the
        // 128-bit hash high half first) gives 4795c17f4e39c700bbc053af4d2fd75b.
        let key = "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener";
        assert_eq!(
            gid(key),
            [
                0x5b, 0xd7, 0x2f, 0x4d, 0xaf, 0x53, 0xc0, 0xbb, // low64, little endian
                0x00, 0xc7, 0x39, 0x4e, 0x7f, 0xc1, 0x95, 0x47, // high64, little endian
            ]
        );
        assert_ne!(
            gid(key),
            gid("@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/talker")
        );
    }
}
