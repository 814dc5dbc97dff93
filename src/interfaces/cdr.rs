//! CDR payloads as ROS 2 stores them: a 4-byte encapsulation header (`00 01 00 00`
//! little endian, `00 00 00 00` big endian), then the CDR body.

use byteorder::{BigEndian, LittleEndian};
use serde::{Serialize, de::DeserializeOwned};

/// Why a CDR payload could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("{len} bytes: shorter than the CDR header")]
    TooShort { len: usize },
    #[error("unknown CDR encapsulation {0:02x} {1:02x}")]
    UnknownEncapsulation(u8, u8),
    /// The body does not fit the type (or the value cannot be written as CDR).
    #[error(transparent)]
    Body(#[from] cdr_encoding::Error),
}

/// `value` as a little-endian CDR payload with its encapsulation header.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value)?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&body);
    Ok(out)
}

/// A CDR payload of either byte order, by its encapsulation header.
pub fn decode<T: DeserializeOwned>(data: &[u8]) -> Result<T, CdrError> {
    if data.len() < 4 {
        return Err(CdrError::TooShort { len: data.len() });
    }
    let body = &data[4..];
    let r = match (data[0], data[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => return Err(CdrError::UnknownEncapsulation(a, b)),
    };
    Ok(r.map(|(v, _)| v)?)
}

/// A CDR body reader for the hand-written decoder below: alignment is relative to
/// the body's start, as in CDR encapsulation.
#[cfg(test)]
struct Cursor<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
}

#[cfg(test)]
impl<'a> Cursor<'a> {
    fn new(data: &'a [u8]) -> Result<Self, String> {
        if data.len() < 4 {
            return Err(format!("{} bytes: shorter than the CDR header", data.len()));
        }
        let little = match (data[0], data[1]) {
            (0, 1) => true,
            (0, 0) => false,
            (a, b) => return Err(format!("unknown CDR encapsulation {a:02x} {b:02x}")),
        };
        Ok(Self {
            body: &data[4..],
            pos: 0,
            little,
        })
    }
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.body.len())
            .ok_or_else(|| {
                format!(
                    "{what}: needs {n} bytes at offset {}, the message has {}",
                    self.pos,
                    self.body.len()
                )
            })?;
        let s = &self.body[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.pos = self.pos.div_ceil(4) * 4;
        let b: [u8; 4] = self.take(4, what)?.try_into().unwrap_or_default();
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
    fn string(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?;
        // CDR strings carry their terminating NUL in the length.
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| format!("{what}: not UTF-8"))
    }
}

/// sensor_msgs/Image decoded by hand from the ROS layout: the tests' oracle for the
/// serde path ([`crate::interfaces::msgs::Image`], whose `data` is one copy too), which the
/// node and replay use.
#[cfg(test)]
fn decode_image(data: &[u8]) -> Result<crate::interfaces::msgs::Image, String> {
    use crate::interfaces::msgs::{Header, Image, Time};
    let mut c = Cursor::new(data)?;
    let sec = c.u32("header.stamp.sec")? as i32;
    let nanosec = c.u32("header.stamp.nanosec")?;
    let frame_id = c.string("header.frame_id")?;
    let height = c.u32("height")?;
    let width = c.u32("width")?;
    let encoding = c.string("encoding")?;
    let is_bigendian = c.u8("is_bigendian")?;
    let step = c.u32("step")?;
    let n = c.u32("data")? as usize;
    let pixels = c.take(n, "data")?.to_vec();
    Ok(Image {
        header: Header {
            stamp: Time { sec, nanosec },
            frame_id,
        },
        height,
        width,
        encoding,
        is_bigendian,
        step,
        data: pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_decoder_equals_serde() {
        use crate::interfaces::msgs::{Header, Image, Time};
        for (frame_id, encoding, w, h) in [
            ("head_rgbd_sensor_rgb_frame", "16UC1", 4u32, 3u32),
            ("", "32FC1", 2, 2),
            ("x", "rgb8", 3, 1),
            ("abc", "mono8", 0, 0),
        ] {
            let bpp = match encoding {
                "16UC1" => 2,
                "32FC1" => 4,
                "rgb8" => 3,
                _ => 1,
            };
            let img = Image {
                header: Header {
                    stamp: Time {
                        sec: 1_767_225_600,
                        nanosec: 123_456_789,
                    },
                    frame_id: frame_id.into(),
                },
                height: h,
                width: w,
                encoding: encoding.into(),
                is_bigendian: 0,
                step: w * bpp,
                data: (0..w * h * bpp).map(|i| (i * 37 % 251) as u8).collect(),
            };
            let bytes = encode(&img).unwrap();
            assert_eq!(decode_image(&bytes).unwrap(), img);
            assert_eq!(decode::<Image>(&bytes).unwrap(), img);
            // Every truncation is an error, never a panic.
            for cut in 0..bytes.len() {
                assert!(decode_image(&bytes[..cut]).is_err(), "cut at {cut}");
            }
        }
        // Big-endian CDR as some DDS vendors send it.
        let be = cdr_encoding::to_vec::<Image, BigEndian>(&Image::default()).unwrap();
        let mut data = vec![0, 0, 0, 0];
        data.extend_from_slice(&be);
        assert_eq!(decode_image(&data).unwrap(), Image::default());
        assert_eq!(decode::<Image>(&data).unwrap(), Image::default());
        // Byte for byte what the derived sequence<uint8> of ros2-interfaces-jazzy's
        // Image writes, both byte orders, with odd lengths that need padding.
        use ros2_interfaces_jazzy::sensor_msgs::msg::Image as Jazzy;
        let ours = Image {
            header: Header {
                stamp: Time { sec: 7, nanosec: 9 },
                frame_id: "abc".into(),
            },
            height: 1,
            width: 5,
            encoding: "mono8".into(),
            is_bigendian: 1,
            step: 5,
            data: vec![1, 2, 3, 4, 5],
        };
        let theirs = Jazzy {
            header: ours.header.clone(),
            height: 1,
            width: 5,
            encoding: "mono8".into(),
            is_bigendian: 1,
            step: 5,
            data: vec![1, 2, 3, 4, 5],
        };
        assert_eq!(
            cdr_encoding::to_vec::<Image, BigEndian>(&ours).unwrap(),
            cdr_encoding::to_vec::<Jazzy, BigEndian>(&theirs).unwrap()
        );
        assert_eq!(encode(&ours).unwrap(), encode(&theirs).unwrap());
        let be = cdr_encoding::to_vec::<Jazzy, BigEndian>(&theirs).unwrap();
        let mut data = vec![0, 0, 0, 0];
        data.extend_from_slice(&be);
        assert_eq!(decode::<Image>(&data).unwrap(), ours);
    }

    #[test]
    fn string_matches_the_ros_layout() {
        // What rosbags writes for std_msgs/String "hi 0".
        let want = b"\x00\x01\x00\x00\x05\x00\x00\x00hi 0\x00";
        assert_eq!(encode(&"hi 0".to_string()).unwrap(), want);
        assert_eq!(decode::<String>(want).unwrap(), "hi 0");
        assert!(decode::<String>(b"\x00\x01").is_err());
        assert!(
            decode::<String>(b"\x07\x07\x00\x00abcd")
                .unwrap_err()
                .to_string()
                .contains("encapsulation")
        );
    }
}
