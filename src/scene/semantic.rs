//! HM3D's `ID.semantic.txt`: a header line with `HM3D Semantic Annotations`, then one object per
//! line, `instanceID,HEXRGB,"category name",regionID` (the name may hold commas).

use super::SceneError;

/// One annotated object.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SemanticObject {
    /// Its instance id.
    pub id: u32,
    /// The colour its triangles carry in the semantic mesh.
    pub rgb: [u8; 3],
    /// The raw category name.
    pub category: String,
    /// The region it is in.
    pub region: i64,
}

/// Parses a semantic file; errors name the line and what is accepted.
pub fn parse_semantic_txt(text: &str, path: &str) -> Result<Vec<SemanticObject>, SceneError> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, header)) if header.contains("HM3D Semantic Annotations") => {}
        _ => return Err(SceneError::malformed(path, "line 1: expected the header 'HM3D Semantic Annotations'")),
    }
    let mut objects = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |what: &str| {
            SceneError::malformed(path, format!("line {}: {what} (accepted: id,HEXRGB,\"category\",region)", i + 1))
        };
        let (id, rest) = line.split_once(',').ok_or_else(|| bad("no fields"))?;
        let (hex, rest) = rest.split_once(',').ok_or_else(|| bad("no colour"))?;
        let rest = rest.trim();
        let (category, region) = match rest.strip_prefix('"') {
            Some(quoted) => {
                let end = quoted.rfind('"').ok_or_else(|| bad("an unclosed quote"))?;
                (quoted[..end].to_string(), quoted[end + 1..].trim_start_matches(','))
            }
            None => {
                let (c, r) = rest.rsplit_once(',').ok_or_else(|| bad("no region"))?;
                (c.to_string(), r)
            }
        };
        let id: u32 = id.trim().parse().map_err(|_| bad("the id is not a whole number"))?;
        let hex = hex.trim();
        if hex.len() != 6 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(bad("the colour is not six hex digits"));
        }
        let channel = |k: usize| u8::from_str_radix(&hex[k..k + 2], 16).expect("checked hex digits");
        let region: i64 = region.trim().parse().map_err(|_| bad("the region is not a whole number"))?;
        objects.push(SemanticObject { id, rgb: [channel(0), channel(2), channel(4)], category, region });
    }
    Ok(objects)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_quoted_names_with_commas_and_names_bad_lines() {
        let text = "HM3D Semantic Annotations\n1,FF0000,\"chair\",3\n2,00ff10,\"table, low\",0\n";
        let objects = parse_semantic_txt(text, "a.txt").unwrap();
        assert_eq!(objects[1], SemanticObject { id: 2, rgb: [0, 255, 16], category: "table, low".into(), region: 0 });
        let err = parse_semantic_txt("HM3D Semantic Annotations\n1,FF00,\"chair\",3\n", "a.txt").unwrap_err();
        assert!(err.to_string().contains("line 2: the colour"), "{err}");
        assert!(parse_semantic_txt("1,FF0000,chair,3", "a.txt").is_err());
    }
}
