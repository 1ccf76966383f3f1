//! The log's `/vsn/camera` channel: each stored frame as Foxglove's protobuf
//! `foxglove.CompressedImage` (the schema of foxglove/schemas' `CompressedImage.proto`, carried
//! in the log as a `FileDescriptorSet`), so the PNG bytes are in the log once and raw, not
//! base64 inside JSON. Logs written before carry the JSON form; `vsn verify` reads both.

use base64::Engine;
use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet, Timestamp};

/// The schema's name, as Foxglove knows it.
pub(crate) const SCHEMA_NAME: &str = "foxglove.CompressedImage";
/// The channel's message encoding (and its schema's).
pub(crate) const ENCODING: &str = "protobuf";

/// `foxglove.CompressedImage`: a compressed image with its time and frame.
#[derive(Clone, PartialEq, Message)]
pub struct CompressedImage {
    /// Timestamp of the image.
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    /// Frame of reference of the image.
    #[prost(string, tag = "4")]
    pub frame_id: String,
    /// The compressed image's bytes (decoding from `Bytes` shares them instead of copying).
    #[prost(bytes = "bytes", tag = "2")]
    pub data: prost::bytes::Bytes,
    /// The image format (`png`).
    #[prost(string, tag = "3")]
    pub format: String,
}

/// The schema data of the channel: a `FileDescriptorSet` of `foxglove/CompressedImage.proto`
/// and the `google/protobuf/timestamp.proto` it imports, as `protoc --include_imports` writes.
pub(crate) fn schema() -> Vec<u8> {
    let field = |name: &str, number: i32, kind: Type, type_name: Option<&str>| FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(Label::Optional as i32),
        r#type: Some(kind as i32),
        type_name: type_name.map(str::to_string),
        json_name: Some(name.to_string()),
        ..Default::default()
    };
    let file = |name: &str, package: &str, dependency: Vec<String>, message: DescriptorProto| FileDescriptorProto {
        name: Some(name.to_string()),
        package: Some(package.to_string()),
        dependency,
        message_type: vec![message],
        syntax: Some("proto3".to_string()),
        ..Default::default()
    };
    let timestamp = DescriptorProto {
        name: Some("Timestamp".to_string()),
        field: vec![field("seconds", 1, Type::Int64, None), field("nanos", 2, Type::Int32, None)],
        ..Default::default()
    };
    let image = DescriptorProto {
        name: Some("CompressedImage".to_string()),
        field: vec![
            field("timestamp", 1, Type::Message, Some(".google.protobuf.Timestamp")),
            field("frame_id", 4, Type::String, None),
            field("data", 2, Type::Bytes, None),
            field("format", 3, Type::String, None),
        ],
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![
            file("google/protobuf/timestamp.proto", "google.protobuf", Vec::new(), timestamp),
            file(
                "foxglove/CompressedImage.proto",
                "foxglove",
                vec!["google/protobuf/timestamp.proto".to_string()],
                image,
            ),
        ],
    }
    .encode_to_vec()
}

/// The `/vsn/camera` message of the PNG frame `png` at `nanoseconds` of log time: what the log
/// holds and what `vsn verify` expects there.
pub(crate) fn message(nanoseconds: u64, png: &[u8]) -> Vec<u8> {
    CompressedImage { data: prost::bytes::Bytes::copy_from_slice(png), ..header(nanoseconds) }.encode_to_vec()
}

/// The message's fields but its PNG.
fn header(nanoseconds: u64) -> CompressedImage {
    let (seconds, nanos) = ((nanoseconds / 1_000_000_000) as i64, (nanoseconds % 1_000_000_000) as i32);
    CompressedImage {
        timestamp: Some(Timestamp { seconds, nanos }),
        frame_id: "camera".to_string(),
        data: prost::bytes::Bytes::new(),
        format: "png".to_string(),
    }
}

/// Whether `data` is byte for byte [`message`]`(nanoseconds, png)`, compared around the PNG in
/// place instead of building that message (a copy of every frame). prost writes a message's
/// fields in the order of their tags: the timestamp (1), the PNG (2: its key, its length, its
/// bytes), the format (3) and the frame (4).
pub(crate) fn is_message(nanoseconds: u64, png: &[u8], data: &[u8]) -> bool {
    if png.is_empty() {
        return message(nanoseconds, png) == data;
    }
    let fields = header(nanoseconds);
    let mut head = CompressedImage { timestamp: fields.timestamp, ..Default::default() }.encode_to_vec();
    head.push(0x12);
    prost::encoding::encode_varint(png.len() as u64, &mut head);
    let tail = CompressedImage { timestamp: None, ..fields }.encode_to_vec();
    data.len() == head.len() + png.len() + tail.len()
        && data[..head.len()] == head[..]
        && data[head.len()..][..png.len()] == *png
        && data[head.len() + png.len()..] == tail[..]
}

/// The same message as logs written before held it: JSON with the PNG in base64.
pub(crate) fn json_message(nanoseconds: u64, png: &[u8]) -> Vec<u8> {
    let image = serde_json::json!({
        "timestamp": {"sec": nanoseconds / 1_000_000_000, "nsec": nanoseconds % 1_000_000_000},
        "frame_id": "camera", "format": "png",
        "data": base64::engine::general_purpose::STANDARD.encode(png),
    });
    image.to_string().into_bytes()
}

/// Whether `data` decodes as the channel's message in `encoding` (`protobuf`, or the older
/// `json`), or what is wrong with it.
pub(crate) fn check(encoding: &str, data: &prost::bytes::Bytes) -> Result<(), String> {
    match encoding {
        ENCODING => CompressedImage::decode(data.clone()).map(|_| ()).map_err(|e| e.to_string()),
        "json" => serde_json::from_slice::<serde::de::IgnoredAny>(data).map(|_| ()).map_err(|e| e.to_string()),
        other => Err(format!("message encoding '{other}' (accepted: protobuf, json)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_is_its_png_bytes_raw_with_the_step_time() {
        let png = [0x89, b'P', b'N', b'G', 1, 2, 3];
        let bytes = message(12_300_000_000, &png);
        let image = CompressedImage::decode(bytes.as_slice()).unwrap();
        assert_eq!(image.timestamp, Some(Timestamp { seconds: 12, nanos: 300_000_000 }));
        assert_eq!((image.frame_id.as_str(), image.format.as_str(), image.data.as_ref()), ("camera", "png", &png[..]));
        assert!(bytes.len() < png.len() + 32, "no base64: {} bytes for {}", bytes.len(), png.len());
        let shared = prost::bytes::Bytes::from;
        assert!(
            check(ENCODING, &shared(bytes.clone())).is_ok() && check("json", &shared(json_message(0, &png))).is_ok()
        );
        assert!(check(ENCODING, &shared(vec![0xff, 0xff])).is_err() && check("cbor", &shared(bytes)).is_err());
    }

    /// The message compared in place is the message built, and a message that differs from it
    /// anywhere (one byte, its length, its time) is not.
    #[test]
    fn a_message_compared_in_place_is_the_one_built() {
        for len in [0, 1, 127, 128, 300, 20_000] {
            let png: Vec<u8> = (0..len).map(|i| (i * 7 % 251) as u8).collect();
            for t in [0, 100_000_000, 12_300_000_000, u64::MAX / 3] {
                let built = message(t, &png);
                assert!(is_message(t, &png, &built), "{len} bytes at {t}");
                assert!(!is_message(t + 100_000_000, &png, &built) && !is_message(t, &png, &built[1..]));
                for at in [0, built.len() / 2, built.len() - 1] {
                    let mut changed = built.clone();
                    changed[at] ^= 1;
                    assert!(!is_message(t, &png, &changed), "{len} bytes at {t}, byte {at} changed");
                }
                let mut longer = built.clone();
                longer.push(0);
                assert!(!is_message(t, &png, &longer));
            }
        }
    }

    #[test]
    fn the_schema_names_foxgloves_fields_by_their_numbers() {
        let set = FileDescriptorSet::decode(schema().as_slice()).unwrap();
        let names: Vec<&str> = set.file.iter().map(|f| f.name()).collect();
        assert_eq!(names, ["google/protobuf/timestamp.proto", "foxglove/CompressedImage.proto"]);
        let image = &set.file[1].message_type[0];
        let fields: Vec<(&str, i32)> = image.field.iter().map(|f| (f.name(), f.number())).collect();
        assert_eq!(fields, [("timestamp", 1), ("frame_id", 4), ("data", 2), ("format", 3)]);
        assert_eq!(format!("{}.{}", set.file[1].package(), image.name()), SCHEMA_NAME);
    }
}
