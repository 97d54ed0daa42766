//! Composition inputs as written on the command line (the jobs take them parsed):
//! `--source file.json:0,3,5` and `--offset b=dx,dy,dz` (sources named a, b, c... in order).

use scores::error::{Error, Result};
use scores::geom::Vec3;
use scores::jobs::compose::SourceSpec;

pub fn parse_source(spec: &str) -> Result<SourceSpec> {
    let bad = |m: &str| Error::invalid(format!("--source {spec:?}"), m.to_string());
    // The part list follows the last ':' when what follows looks like a list (paths may hold ':').
    if let Some((path, list)) = spec.rsplit_once(':') {
        if !list.is_empty() && list.chars().all(|c| c.is_ascii_digit() || c == ',' || c == ' ') {
            let parts = list
                .split(',')
                .map(|s| {
                    s.trim()
                        .parse::<usize>()
                        .map_err(|_| bad(&format!("{s:?} is not a part index")))
                })
                .collect::<Result<Vec<_>>>()?;
            if path.is_empty() {
                return Err(bad("no file before ':'"));
            }
            return Ok(SourceSpec {
                path: path.into(),
                parts: Some(parts),
            });
        }
        // `a.json:abc`: the file exists without the suffix, so the suffix was meant as parts.
        if !std::path::Path::new(spec).exists() && std::path::Path::new(path).is_file() {
            return Err(bad(&format!(
                "{list:?} after ':' is not a list of part indices (write e.g. {path}:0,1,2)"
            )));
        }
    }
    if spec.is_empty() {
        return Err(bad("empty"));
    }
    Ok(SourceSpec {
        path: spec.into(),
        parts: None,
    })
}

/// Index of a source name: `a` = 0, `b` = 1, ... (or a 1-based number).
pub fn source_index(name: &str) -> Option<usize> {
    let name = name.trim();
    if let Ok(n) = name.parse::<usize>() {
        return n.checked_sub(1);
    }
    let mut c = name.chars();
    match (c.next(), c.next()) {
        (Some(ch), None) if ch.is_ascii_lowercase() => Some(ch as usize - 'a' as usize),
        _ => None,
    }
}

/// Splits `NAME=VALUE` of a per-source flag: the source's index (checked against `sources`)
/// and the value text. `form` is what the flag expects, for the message.
fn named_source<'a>(
    spec: &'a str,
    sources: usize,
    form: &str,
    bad: &dyn Fn(String) -> Error,
) -> Result<(usize, &'a str)> {
    let (name, v) = spec
        .split_once('=')
        .ok_or_else(|| bad(format!("expected {form}")))?;
    let idx = source_index(name).ok_or_else(|| {
        bad(format!(
            "{name:?} is not a source name (a, b, c... or 1, 2, 3...)"
        ))
    })?;
    if idx >= sources {
        return Err(bad(format!("there is no source {name} (there are {sources})")));
    }
    Ok((idx, v))
}

/// `name=dx,dy,dz`: an offset for one source.
pub fn parse_offset(spec: &str, sources: usize) -> Result<(usize, Vec3)> {
    let bad = |m: String| Error::invalid(format!("--offset {spec:?}"), m);
    let (idx, v) = named_source(spec, sources, "NAME=dx,dy,dz", &bad)?;
    let xs: Vec<f64> = v
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("{s:?} is not a number")))
        })
        .collect::<Result<_>>()?;
    if xs.len() != 3 || xs.iter().any(|x| !x.is_finite()) {
        return Err(bad("expected three finite numbers".into()));
    }
    Ok((idx, Vec3::new(xs[0], xs[1], xs[2])))
}

/// `name=axis:degrees` (axis x, y or z): a rotation of one source about its centroid.
pub fn parse_rotation(spec: &str, sources: usize) -> Result<(usize, nalgebra::Matrix3<f64>)> {
    let bad = |m: String| Error::invalid(format!("--rotate {spec:?}"), m);
    let (idx, v) = named_source(spec, sources, "NAME=AXIS:DEGREES, e.g. b=y:90", &bad)?;
    let (axis, deg) = v
        .split_once(':')
        .ok_or_else(|| bad("expected AXIS:DEGREES after '='".into()))?;
    let axis = match axis.trim() {
        "x" | "X" => Vec3::x_axis(),
        "y" | "Y" => Vec3::y_axis(),
        "z" | "Z" => Vec3::z_axis(),
        other => return Err(bad(format!("{other:?} is not an axis (x, y or z)"))),
    };
    let deg: f64 = deg
        .trim()
        .parse()
        .ok()
        .filter(|d: &f64| d.is_finite())
        .ok_or_else(|| bad(format!("{deg:?} is not a finite number of degrees")))?;
    Ok((
        idx,
        *nalgebra::Rotation3::from_axis_angle(&axis, deg.to_radians()).matrix(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn rotations_parse() {
        let (i, r) = parse_rotation("b=y:90", 2).unwrap();
        assert_eq!(i, 1);
        // A quarter turn about y takes x to -z.
        assert!((r * Vec3::x() - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(parse_rotation("c=y:90", 2)
            .unwrap_err()
            .to_string()
            .contains("no source c"));
        assert!(parse_rotation("a=w:90", 2).is_err());
        assert!(parse_rotation("a=y:nan", 2).is_err());
        assert!(parse_rotation("a=y", 2).is_err());
    }

    #[test]
    fn sources_parse() {
        assert_eq!(
            parse_source("a.json:0,3,5").unwrap(),
            SourceSpec {
                path: "a.json".into(),
                parts: Some(vec![0, 3, 5])
            }
        );
        assert_eq!(parse_source("C:/x/b.json").unwrap().parts, None);
        assert_eq!(
            parse_source("dir:odd/b.json:2").unwrap().path,
            PathBuf::from("dir:odd/b.json")
        );
        assert!(parse_source("a.json:1,,2").is_err());
        assert!(parse_source(":1").is_err());
        assert!(parse_source("").is_err());
    }

    #[test]
    fn offsets_parse() {
        assert_eq!(
            parse_offset("b=0.1,0,-2", 2).unwrap(),
            (1, Vec3::new(0.1, 0.0, -2.0))
        );
        assert_eq!(parse_offset("1=0,0,0", 2).unwrap().0, 0);
        assert!(parse_offset("c=0,0,0", 2)
            .unwrap_err()
            .to_string()
            .contains("no source c"));
        assert!(parse_offset("b=0,0", 2).is_err());
        assert!(parse_offset("b=0,nan,0", 2).is_err());
        assert!(parse_offset("b", 2).is_err());
    }
}
