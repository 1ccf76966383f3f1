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
    /// The compressed image's bytes.
    #[prost(bytes = "vec", tag = "2")]
    pub data: Vec<u8>,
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
    let (seconds, nanos) = ((nanoseconds / 1_000_000_000) as i64, (nanoseconds % 1_000_000_000) as i32);
    CompressedImage {
        timestamp: Some(Timestamp { seconds, nanos }),
        frame_id: "camera".to_string(),
        data: png.to_vec(),
        format: "png".to_string(),
    }
    .encode_to_vec()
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
pub(crate) fn check(encoding: &str, data: &[u8]) -> Result<(), String> {
    match encoding {
        ENCODING => CompressedImage::decode(data).map(|_| ()).map_err(|e| e.to_string()),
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
        assert_eq!(
            (image.frame_id.as_str(), image.format.as_str(), image.data.as_slice()),
            ("camera", "png", &png[..])
        );
        assert!(bytes.len() < png.len() + 32, "no base64: {} bytes for {}", bytes.len(), png.len());
        assert!(check(ENCODING, &bytes).is_ok() && check("json", &json_message(0, &png)).is_ok());
        assert!(check(ENCODING, &[0xff, 0xff]).is_err() && check("cbor", &bytes).is_err());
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
