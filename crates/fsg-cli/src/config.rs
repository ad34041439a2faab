//! TOML configuration files: `fsg-cli config` prints the defaults, `--config FILE` loads one,
//! and every results folder gets the `config.toml` of its run.
//!
//! The file is the serde form of [`PipelineConfig`] (fsg-core's `serde` feature): one table per
//! stage, enums as snake_case strings (`mode = "paper"`), enums with data as inline tables
//! (`schedule = { every_scans = 10 }`). Every key is optional and takes the default system's
//! value when absent ([`PipelineConfig::default`]); an unknown key is an error naming it (`deny_unknown_fields`), and the values
//! are checked by [`PipelineConfig::validate`].
//!
//! The comments of the printed defaults are the doc comments of the fsg-core config structs,
//! read at run time from the sources embedded with `include_str!` (no build script, nothing
//! written twice): a field's `///` lines become its `#` lines.

use anyhow::Context;
use std::collections::BTreeMap;
use std::path::Path;

use fsg_core::PipelineConfig;

/// The fsg-core sources that define the configuration structs and enums.
const SOURCES: [&str; 15] = [
    include_str!("../../fsg-core/src/pipeline.rs"),
    include_str!("../../fsg-core/src/sensor/mod.rs"),
    include_str!("../../fsg-core/src/geometry.rs"),
    include_str!("../../fsg-core/src/odometry/wheel.rs"),
    include_str!("../../fsg-core/src/frontend/grid/config.rs"),
    include_str!("../../fsg-core/src/frontend/extract.rs"),
    include_str!("../../fsg-core/src/frontend/cluster.rs"),
    include_str!("../../fsg-core/src/frontend/iepf.rs"),
    include_str!("../../fsg-core/src/frontend/linefit.rs"),
    include_str!("../../fsg-core/src/matching/wlsm/config.rs"),
    include_str!("../../fsg-core/src/odometry/altodom/config.rs"),
    include_str!("../../fsg-core/src/ekf/mod.rs"),
    include_str!("../../fsg-core/src/global/hierarchy.rs"),
    include_str!("../../fsg-core/src/global/graph.rs"),
    include_str!("../../fsg-core/src/matching/correlative/config.rs"),
];

/// A documented item (field or variant) of a struct or enum.
#[derive(Debug, Clone, Default)]
struct Item {
    name: String,
    ty: String,
    doc: Vec<String>,
}

/// The struct fields and enum variants of the sources, by type name, in declaration order.
#[derive(Debug, Default)]
struct Docs {
    structs: BTreeMap<String, Vec<Item>>,
    enums: BTreeMap<String, Vec<Item>>,
}

/// serde's `rename_all = "snake_case"` of a variant name.
fn snake_case(name: &str) -> String {
    let mut s = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() {
            if i > 0 {
                s.push('_');
            }
            s.extend(c.to_lowercase());
        } else {
            s.push(c);
        }
    }
    s
}

fn parse_docs() -> Docs {
    let mut docs = Docs::default();
    for src in SOURCES {
        let mut lines = src.lines();
        while let Some(line) = lines.next() {
            let (is_struct, rest) = if let Some(r) = line.strip_prefix("pub struct ") {
                (true, r)
            } else if let Some(r) = line.strip_prefix("pub enum ") {
                (false, r)
            } else {
                continue;
            };
            let Some(name) = rest.strip_suffix(" {") else {
                continue;
            };
            let mut items = Vec::new();
            let mut doc = Vec::new();
            for l in lines.by_ref() {
                if l == "}" {
                    break;
                }
                // Only the items at the first indentation level (not struct-variant fields).
                let Some(t) = l.strip_prefix("    ").filter(|t| !t.starts_with(' ')) else {
                    continue;
                };
                if let Some(d) = t.strip_prefix("///") {
                    doc.push(d.strip_prefix(' ').unwrap_or(d).to_owned());
                } else if t.starts_with("#[") {
                } else if is_struct {
                    if let Some((n, ty)) = t
                        .strip_prefix("pub ")
                        .and_then(|f| f.strip_suffix(','))
                        .and_then(|f| f.split_once(": "))
                    {
                        items.push(Item {
                            name: n.to_owned(),
                            ty: ty.to_owned(),
                            doc: std::mem::take(&mut doc),
                        });
                    }
                } else {
                    let n: String = t
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect();
                    if !n.is_empty() {
                        items.push(Item {
                            name: snake_case(&n),
                            ty: String::new(),
                            doc: std::mem::take(&mut doc),
                        });
                    }
                }
            }
            let map = if is_struct {
                &mut docs.structs
            } else {
                &mut docs.enums
            };
            map.insert(name.to_owned(), items);
        }
    }
    docs
}

fn comment(out: &mut String, indent: &str, doc: &[String]) {
    for d in doc {
        if d.is_empty() {
            out.push_str(&format!("{indent}#\n"));
        } else {
            out.push_str(&format!("{indent}# {d}\n"));
        }
    }
}

/// A value on one line (inline tables for enums with data).
fn inline(v: &toml::Value) -> String {
    match v {
        toml::Value::Table(t) => {
            let inner: Vec<String> = t
                .iter()
                .map(|(k, v)| format!("{k} = {}", inline(v)))
                .collect();
            format!("{{ {} }}", inner.join(", "))
        }
        other => other.to_string(),
    }
}

fn emit_table(out: &mut String, docs: &Docs, ty: &str, path: &str, table: &toml::Table) {
    let fields = docs.structs.get(ty).cloned().unwrap_or_default();
    let mut sub = Vec::new();
    let mut done = Vec::new();
    for f in &fields {
        let Some(v) = table.get(&f.name) else {
            continue;
        };
        done.push(f.name.clone());
        if v.is_table() && docs.structs.contains_key(&f.ty) {
            sub.push(f.clone());
            continue;
        }
        comment(out, "", &f.doc);
        if let Some(variants) = docs.enums.get(&f.ty) {
            out.push_str("# One of:\n");
            for var in variants {
                // The variant's first paragraph.
                let first: Vec<&str> = var
                    .doc
                    .iter()
                    .take_while(|l| !l.is_empty())
                    .map(|l| l.as_str())
                    .collect();
                out.push_str(&format!("#   {}: {}\n", var.name, first.join(" ")));
            }
        }
        out.push_str(&format!("{} = {}\n\n", f.name, inline(v)));
    }
    // Keys the doc parser did not find (none when the sources parse as expected).
    for (k, v) in table {
        if !done.contains(k) {
            if v.is_table() {
                sub.push(Item {
                    name: k.clone(),
                    ty: String::new(),
                    doc: Vec::new(),
                });
            } else {
                out.push_str(&format!("{k} = {}\n\n", inline(v)));
            }
        }
    }
    for f in sub {
        let p = if path.is_empty() {
            f.name.clone()
        } else {
            format!("{path}.{}", f.name)
        };
        let Some(toml::Value::Table(t)) = table.get(&f.name) else {
            continue;
        };
        out.push_str(&format!("{}\n", "#".repeat(98)));
        comment(out, "", &f.doc);
        out.push_str(&format!("[{p}]\n\n"));
        emit_table(out, docs, &f.ty, &p, t);
    }
}

/// `config` as commented TOML, with the `header` lines as comments on top.
pub fn to_toml(config: &PipelineConfig, header: &[String]) -> anyhow::Result<String> {
    let text = toml::to_string(config).context("configuration to TOML")?;
    let table: toml::Table = text.parse().context("configuration to TOML")?;
    let docs = parse_docs();
    let mut out = String::new();
    comment(&mut out, "", header);
    out.push('\n');
    emit_table(&mut out, &docs, "PipelineConfig", "", &table);
    while out.ends_with("\n\n") {
        out.pop();
    }
    Ok(out)
}

/// A configuration from TOML text: missing keys take the defaults; unknown keys, values of
/// the wrong type and values out of their domain are errors naming the key.
pub fn from_toml(text: &str) -> anyhow::Result<PipelineConfig> {
    let c: PipelineConfig = toml::from_str(text)?;
    c.validate()?;
    Ok(c)
}

/// Loads a configuration file (errors name the file).
pub fn load(path: &Path) -> anyhow::Result<PipelineConfig> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    from_toml(&text).with_context(|| path.display().to_string())
}

/// The header of `fsg-cli config`.
pub fn defaults_header() -> Vec<String> {
    vec![
        "fsgslam pipeline configuration: one system's defaults (`fsg-cli config --mode NAME`)."
            .into(),
        "The system is `mode` with `hierarchy.enabled`: hierarchical = paper with local maps."
            .into(),
        "Load with `fsg-cli replay|run|demo --config FILE`. Every key is optional: a missing key"
            .into(),
        "takes the default system's value (the hierarchical one's, whatever mode says), an".into(),
        "unknown key is an error. Units are given in each comment.".into(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_bit_for_bit_with_comments() {
        let c = PipelineConfig::default();
        let text = to_toml(&c, &defaults_header()).unwrap();
        assert_eq!(from_toml(&text).unwrap(), c);
        // Doc comments reached the file: one of a nested stage and an enum listing.
        assert!(text.contains("[ekf]"), "{text}");
        assert!(text.contains("[extractor.split]"), "{text}");
        assert!(text.contains("#   point_to_line:"), "{text}");
        assert!(
            text.contains("# Scan matching leaves out the beams"),
            "{text}"
        );
    }

    #[test]
    fn non_default_values_round_trip() {
        let mut c = PipelineConfig::baseline();
        c.schedule = fsg_core::pipeline::FeatureSchedule::Travel {
            metres: 0.5,
            radians: 0.25,
        };
        c.ekf.validation = fsg_core::ekf::FeatureValidation::Tentative {
            confirm_after: 3,
            max_age: 7,
        };
        c.sensor.range_mode = fsg_core::sensor::RangeMode::Cm80;
        c.mount = fsg_core::Pose2::new(0.1, -0.2, 0.3);
        c.grid.decay = 0.1 + 0.2; // not a short decimal
        let text = to_toml(&c, &[]).unwrap();
        assert_eq!(from_toml(&text).unwrap(), c, "{text}");
    }

    #[test]
    fn partial_files_take_defaults_and_bad_keys_are_named() {
        let c = from_toml("mode = \"paper\"\n[grid]\ncell_size_m = 0.1\n").unwrap();
        assert_eq!(c.grid.cell_size_m, 0.1);
        // The rest is the default system's: local maps on.
        assert_eq!(c.system(), fsg_core::System::Hierarchical);
        let c = from_toml("[hierarchy]\nenabled = false\n").unwrap();
        assert_eq!(c.system(), fsg_core::System::Paper);
        assert_eq!(c.ekf, PipelineConfig::hierarchical().ekf);
        assert_eq!(c.wlsm, fsg_core::matching::wlsm::WlsmConfig::default());
        let e = format!("{:#}", from_toml("[grid]\ncel_size_m = 0.1\n").unwrap_err());
        assert!(e.contains("cel_size_m"), "{e}");
        let e = format!(
            "{:#}",
            from_toml("[wlsm]\nmodel = \"nearest\"\n").unwrap_err()
        );
        assert!(e.contains("nearest"), "{e}");
        let e = format!(
            "{:#}",
            from_toml("[grid]\ncell_size_m = -1.0\n").unwrap_err()
        );
        assert!(e.contains("grid.cell_size_m"), "{e}");
        let e = format!(
            "{:#}",
            from_toml("schedule = { every_scans = 1 }\n").unwrap_err()
        );
        assert!(e.contains("pipeline.schedule"), "{e}");
    }
}
