//! CDR payloads as ROS 2 stores them: a 4-byte encapsulation header (`00 01 00 00`
//! little endian, `00 00 00 00` big endian), then the CDR body.

use byteorder::{BigEndian, LittleEndian};
use serde::{Serialize, de::DeserializeOwned};

pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&body);
    Ok(out)
}

pub fn decode<T: DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    if data.len() < 4 {
        return Err(format!("{} bytes: shorter than the CDR header", data.len()));
    }
    let body = &data[4..];
    let r = match (data[0], data[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => return Err(format!("unknown CDR encapsulation {a:02x} {b:02x}")),
    };
    r.map(|(v, _)| v).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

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
                .contains("encapsulation")
        );
    }
}
