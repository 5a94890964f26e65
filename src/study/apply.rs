//! Applying parameter values to the system file as a TOML tree: `SECTION.NAME.FIELD[i]` for
//! the named tables (`connector`, `part`, `rigid_body`, `frame`, `imbalance`, `sensor`,
//! `order`), `SECTION.FIELD[i]` for plain tables (`operating`, `analysis`).
//!
//! `part.NAME.mesh.KEY....FIELD[i]` edits the part's mesh definition instead (the TOML that
//! the part's recipe generates its mesh from, keys below its `[part]` table, e.g.
//! `part.core_bit.mesh.tube.length`): the edited definition and recipe are written
//! content-addressed under the superelement cache (`study_parts/`), so each distinct
//! geometry is reduced once and then read from the cache like any other part.
//!
//! Editing the tree (rather than the resolved model) keeps every check of the system file
//! in force for each variant, and the serialized text is loaded with the original path so
//! relative recipe paths still resolve.

use super::spec::ParamValue;
use crate::error::InputError;

/// A parsed parameter path.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldPath {
    /// Top-level key of the system file.
    pub section: String,
    /// Entry name for arrays of tables.
    pub entry: Option<String>,
    /// Field.
    pub field: String,
    /// Array index.
    pub index: Option<usize>,
    /// For mesh parameters: the table path below `[part]` of the part definition (empty for
    /// edits of the system file).
    pub mesh: Vec<String>,
    /// This is a mesh parameter (`part.NAME.mesh....`).
    pub is_mesh: bool,
}

const NAMED: &[&str] = &["connector", "part", "rigid_body", "frame", "imbalance", "sensor", "order"];
const PLAIN: &[&str] = &["operating", "analysis"];

/// Parse `connector.hand_arm.stiffness[1]` and the like.
pub fn parse_path(p: &str) -> Result<FieldPath, String> {
    let segs: Vec<&str> = p.split('.').collect();
    let mut mesh = Vec::new();
    let mut is_mesh = false;
    let (section, entry, last) = match segs.as_slice() {
        ["part", n, "mesh", rest @ ..] => {
            let Some((f, tables)) = rest.split_last() else { return Err("expected part.NAME.mesh.KEY (a key of the part definition below [part])".into()) };
            if tables.iter().chain(std::iter::once(f)).any(|s| s.is_empty()) {
                return Err("empty key in the mesh path".into());
            }
            mesh = tables.iter().map(|s| s.to_string()).collect();
            is_mesh = true;
            ("part".to_string(), Some(n.to_string()), *f)
        }
        [s, n, f] if NAMED.contains(s) => (s.to_string(), Some(n.to_string()), *f),
        [s, f] if PLAIN.contains(s) => (s.to_string(), None, *f),
        [s, ..] if NAMED.contains(s) => return Err(format!("expected {s}.NAME.FIELD")),
        [s, ..] if PLAIN.contains(s) => return Err(format!("expected {s}.FIELD")),
        [s, ..] => return Err(format!("unknown section '{s}' (use one of {NAMED:?} as SECTION.NAME.FIELD, or {PLAIN:?} as SECTION.FIELD)")),
        [] => return Err("empty path".into()),
    };
    let (field, index) = match last.split_once('[') {
        None => (last.to_string(), None),
        Some((f, rest)) => {
            let i = rest.strip_suffix(']').and_then(|s| s.trim().parse::<usize>().ok()).ok_or_else(|| format!("bad index in '{last}' (expected FIELD[i], i >= 0)"))?;
            (f.to_string(), Some(i))
        }
    };
    if is_mesh {
        if field.is_empty() || ["kind", "name", "units", "material"].contains(&field.as_str()) {
            return Err(format!("mesh field '{field}' cannot be varied (only numbers and number arrays)"));
        }
        return Ok(FieldPath { section, entry, field, index, mesh, is_mesh });
    }
    if field.is_empty() || ["name", "law", "a", "b", "recipe", "parent", "frame", "body", "point", "rotor", "reference", "variant", "relative_to"].contains(&field.as_str()) {
        return Err(format!("field '{field}' cannot be varied (only numbers and number arrays)"));
    }
    Ok(FieldPath { section, entry, field, index, mesh, is_mesh })
}

fn to_toml(x: f64, like: Option<&toml::Value>) -> toml::Value {
    // Integer fields (e.g. analysis.modes) stay integers when the value is integral.
    if matches!(like, Some(toml::Value::Integer(_))) && x.fract() == 0.0 && x.abs() < 9e15 {
        toml::Value::Integer(x as i64)
    } else {
        toml::Value::Float(x)
    }
}

fn as_num(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Set (or, with `scale`, multiply) the field at `path` in the system tree. Errors say what
/// is missing, e.g. "no connector 'handarm' (the file has [...])".
pub fn apply(root: &mut toml::Table, fp: &FieldPath, value: &ParamValue, scale: bool) -> Result<(), String> {
    let table: &mut toml::Table = match &fp.entry {
        None => match root.get_mut(&fp.section) {
            Some(toml::Value::Table(t)) => t,
            _ => return Err(format!("the system file has no [{}] table", fp.section)),
        },
        Some(name) => {
            let arr = match root.get_mut(&fp.section) {
                Some(toml::Value::Array(a)) => a,
                _ => return Err(format!("no {} '{name}' (the system file has no [[{}]])", fp.section, fp.section)),
            };
            let names: Vec<String> = arr.iter().filter_map(|v| v.get("name").and_then(|n| n.as_str()).map(str::to_string)).collect();
            match arr.iter_mut().find(|v| v.get("name").and_then(|n| n.as_str()) == Some(name.as_str())).and_then(|v| v.as_table_mut()) {
                Some(t) => t,
                None => return Err(format!("no {} '{name}' (the file has {names:?})", fp.section)),
            }
        }
    };
    set_field(table, fp, value, scale)
}

/// Set (or scale) `fp.field[fp.index]` in `table`.
fn set_field(table: &mut toml::Table, fp: &FieldPath, value: &ParamValue, scale: bool) -> Result<(), String> {
    let f = &fp.field;
    match (fp.index, value) {
        (Some(i), ParamValue::Num(x)) => {
            let arr = match table.get_mut(f) {
                Some(toml::Value::Array(a)) => a,
                Some(_) => return Err(format!("'{f}' is not an array")),
                None => return Err(format!("'{f}' is not set in the system file (an index needs an existing array)")),
            };
            let n = arr.len();
            let slot = arr.get_mut(i).ok_or_else(|| format!("index {i} out of range: '{f}' has {n} entries"))?;
            let old = as_num(slot).ok_or_else(|| format!("'{f}[{i}]' is not a number"))?;
            let new = if scale { old * x } else { *x };
            *slot = to_toml(new, Some(slot));
        }
        (Some(_), ParamValue::Array(_)) => return Err(format!("'{f}[i]' takes a number, not a list")),
        (None, ParamValue::Num(x)) => match table.get_mut(f) {
            Some(toml::Value::Array(a)) if scale => {
                for (j, slot) in a.iter_mut().enumerate() {
                    let old = as_num(slot).ok_or_else(|| format!("'{f}[{j}]' is not a number"))?;
                    *slot = to_toml(old * x, Some(slot));
                }
            }
            Some(toml::Value::Array(_)) => return Err(format!("'{f}' is an array: give a list per value, an index '{f}[i]', or scale = true")),
            Some(slot) => {
                let old = as_num(slot).ok_or_else(|| format!("'{f}' is not a number"))?;
                let new = if scale { old * x } else { *x };
                *slot = to_toml(new, Some(slot));
            }
            None if scale => return Err(format!("'{f}' is not set in the system file, so it cannot be scaled")),
            // Absent fields with defaults (e.g. a frame's speed_ratio) may be set; a typo is
            // caught by the system file's own check of unknown keys.
            None => {
                table.insert(f.clone(), toml::Value::Float(*x));
            }
        },
        (None, ParamValue::Array(v)) => {
            let old = table.get(f).cloned();
            let new: Vec<toml::Value> = match (&old, scale) {
                (Some(toml::Value::Array(a)), true) => {
                    if a.len() != v.len() {
                        return Err(format!("'{f}' has {} entries, the scale list {}", a.len(), v.len()));
                    }
                    a.iter().zip(v).map(|(o, s)| as_num(o).map(|x| to_toml(x * s, Some(o))).ok_or_else(|| format!("'{f}' holds non-numbers"))).collect::<Result<_, _>>()?
                }
                (_, true) => return Err(format!("'{f}' is not an array in the system file, so it cannot be scaled by a list")),
                // Tables (e.g. a bearing's load-deflection points) may change length.
                (Some(toml::Value::Array(_)), false) => v.iter().map(|x| toml::Value::Float(*x)).collect(),
                (Some(_), false) => return Err(format!("'{f}' is a number, not an array")),
                (None, false) => v.iter().map(|x| toml::Value::Float(*x)).collect(),
            };
            table.insert(f.clone(), toml::Value::Array(new));
        }
    }
    Ok(())
}

/// Apply a mesh parameter to a part definition tree (keys below `[part]`).
pub fn apply_mesh(def: &mut toml::Table, fp: &FieldPath, value: &ParamValue, scale: bool) -> Result<(), String> {
    let mut t = match def.get_mut("part") {
        Some(toml::Value::Table(t)) => t,
        _ => return Err("the part definition has no [part] table".into()),
    };
    let mut at = String::from("part");
    for k in &fp.mesh {
        at += &format!(".{k}");
        // `key[i]`: entry i of an array of tables (e.g. `segment[0]` of a stepped shaft).
        let (key, idx) = match k.split_once('[') {
            Some((a, rest)) => (a, Some(rest.strip_suffix(']').and_then(|x| x.trim().parse::<usize>().ok()).ok_or_else(|| format!("bad index in '{k}'"))?)),
            None => (k.as_str(), None),
        };
        t = match (t.get_mut(key), idx) {
            (Some(toml::Value::Table(x)), None) => x,
            (Some(toml::Value::Array(a)), Some(i)) => {
                let n = a.len();
                match a.get_mut(i) {
                    Some(toml::Value::Table(x)) => x,
                    Some(_) => return Err(format!("'{at}' is not a table")),
                    None => return Err(format!("'{at}': index {i} out of range ({n} entries)")),
                }
            }
            (Some(toml::Value::Array(_)), None) => return Err(format!("'{at}' is an array of tables: give an index, e.g. {key}[0]")),
            (Some(_), _) => return Err(format!("'{at}' is not a table")),
            (None, _) => return Err(format!("the part definition has no [{at}]")),
        };
    }
    if t.get(&fp.field).is_none() {
        // Unlike system fields, mesh keys have no schema check downstream: a typo must fail.
        let keys: Vec<&str> = t.keys().map(String::as_str).collect();
        return Err(format!("[{at}] has no key '{}' (it has {keys:?})", fp.field));
    }
    set_field(t, fp, value, scale)
}

/// The parts of a design with mesh parameters: per part name, its recipe tree (with `part`
/// resolved to an absolute path) and its definition tree.
#[derive(Debug, Clone)]
pub struct MeshBase {
    /// Part name in the system file.
    pub part: String,
    /// Recipe file (as given, resolved against the system file's folder).
    pub recipe_path: std::path::PathBuf,
    /// The recipe tree.
    pub recipe: toml::Table,
    /// The part definition tree.
    pub def: toml::Table,
}

/// Read the recipe and part definition of part `name` of the system tree `base`.
pub fn read_mesh_base(base: &toml::Table, system_dir: &std::path::Path, name: &str) -> Result<MeshBase, String> {
    let parts = base.get("part").and_then(|v| v.as_array()).ok_or_else(|| format!("no part '{name}' (the system file has no [[part]])"))?;
    let names: Vec<&str> = parts.iter().filter_map(|v| v.get("name").and_then(|n| n.as_str())).collect();
    let entry = parts.iter().find(|v| v.get("name").and_then(|n| n.as_str()) == Some(name)).ok_or_else(|| format!("no part '{name}' (the file has {names:?})"))?;
    let rel = entry.get("recipe").and_then(|v| v.as_str()).ok_or_else(|| format!("part '{name}' has no recipe"))?;
    let recipe_path = system_dir.join(rel);
    let rtext = std::fs::read_to_string(&recipe_path).map_err(|e| format!("part '{name}': recipe {}: {e}", recipe_path.display()))?;
    let mut recipe: toml::Table = toml::from_str(&rtext).map_err(|e| format!("recipe {}: {}", recipe_path.display(), e.message()))?;
    let prel = recipe.get("part").and_then(|v| v.as_str()).ok_or_else(|| format!("recipe {}: no 'part' file (a mesh parameter needs a generated part)", recipe_path.display()))?;
    let def_path = recipe_path.parent().unwrap_or(std::path::Path::new(".")).join(prel);
    if def_path.extension().and_then(|e| e.to_str()) != Some("toml") {
        return Err(format!("recipe {}: part '{}' is not a part definition (.toml): its mesh cannot be varied", recipe_path.display(), def_path.display()));
    }
    let dtext = std::fs::read_to_string(&def_path).map_err(|e| format!("part definition {}: {e}", def_path.display()))?;
    let def: toml::Table = toml::from_str(&dtext).map_err(|e| format!("part definition {}: {}", def_path.display(), e.message()))?;
    let abs = std::fs::canonicalize(&def_path).unwrap_or(def_path);
    recipe.insert("part".into(), toml::Value::String(abs.display().to_string()));
    Ok(MeshBase { part: name.to_string(), recipe_path, recipe, def })
}

/// The system text of one variant: every parameter applied to `base`, with errors naming the
/// parameter (1-based) and its path. Mesh parameters are applied to the part definitions in
/// `meshes`; the edited definitions are written under `parts_dir` (content-addressed, only
/// when `parts_dir` is given; without it the text keeps the original recipe: a check).
pub fn variant_text(base: &toml::Table, paths: &[(String, FieldPath, bool)], values: &[ParamValue], meshes: &[MeshBase], parts_dir: Option<&std::path::Path>) -> anyhow::Result<String> {
    let mut t = base.clone();
    let mut defs: Vec<Option<toml::Table>> = vec![None; meshes.len()];
    for (k, ((p, fp, scale), v)) in paths.iter().zip(values).enumerate() {
        let who = |m: String| InputError::Entity(format!("parameter {}: path '{p}': {m}", k + 1));
        if fp.is_mesh {
            let name = fp.entry.as_deref().unwrap_or("");
            let i = meshes.iter().position(|m| m.part == name).ok_or_else(|| who(format!("no part '{name}'")))?;
            let d = defs[i].get_or_insert_with(|| meshes[i].def.clone());
            apply_mesh(d, fp, v, *scale).map_err(who)?;
        } else {
            apply(&mut t, fp, v, *scale).map_err(who)?;
        }
    }
    if let Some(dir) = parts_dir {
        for (m, d) in meshes.iter().zip(&defs) {
            let Some(d) = d else { continue };
            let dtext = toml::to_string(d)?;
            let key = crate::reduction::cache::key_hex(blake3::hash(dtext.as_bytes()).as_bytes());
            let folder = dir.join(format!("{}-{}", m.part, &key[..16]));
            std::fs::create_dir_all(&folder).map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", folder.display()))?;
            // Absolute: the system loader resolves recipes against the system file's folder.
            let folder = std::fs::canonicalize(&folder).map_err(|e| anyhow::anyhow!("{}: {e}", folder.display()))?;
            let def_file = folder.join("part.toml");
            let mut recipe = m.recipe.clone();
            recipe.insert("part".into(), toml::Value::String(def_file.display().to_string()));
            let rtext = toml::to_string(&recipe)?;
            let recipe_file = folder.join("recipe.toml");
            if !(recipe_file.exists() && std::fs::read_to_string(&recipe_file).ok().as_deref() == Some(rtext.as_str())) {
                crate::atomic_write::write_atomic(&def_file, dtext.as_bytes())?;
                crate::atomic_write::write_atomic(&recipe_file, rtext.as_bytes())?;
            }
            if let Some(arr) = t.get_mut("part").and_then(|v| v.as_array_mut()) {
                for e in arr.iter_mut() {
                    if e.get("name").and_then(|n| n.as_str()) == Some(m.part.as_str()) {
                        if let Some(tab) = e.as_table_mut() {
                            tab.insert("recipe".into(), toml::Value::String(recipe_file.display().to_string()));
                        }
                    }
                }
            }
        }
    }
    Ok(toml::to_string(&t)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_and_edits() {
        let mut t: toml::Table = toml::from_str("[operating]\nspeed_range_rpm = [0.0, 10.0]\n[[connector]]\nname = \"c\"\nstiffness = [1.0, 2.0]\n[[frame]]\nname = \"f\"\n").unwrap();
        apply(&mut t, &parse_path("connector.c.stiffness[1]").unwrap(), &ParamValue::Num(5.0), false).unwrap();
        apply(&mut t, &parse_path("connector.c.stiffness").unwrap(), &ParamValue::Num(2.0), true).unwrap();
        apply(&mut t, &parse_path("frame.f.speed_ratio").unwrap(), &ParamValue::Num(0.5), false).unwrap();
        apply(&mut t, &parse_path("operating.speed_range_rpm[1]").unwrap(), &ParamValue::Num(20.0), false).unwrap();
        assert_eq!(t["connector"][0]["stiffness"].as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect::<Vec<_>>(), vec![2.0, 10.0]);
        assert_eq!(t["frame"][0]["speed_ratio"].as_float(), Some(0.5));
        assert_eq!(t["operating"]["speed_range_rpm"][1].as_float(), Some(20.0));
        let err = apply(&mut t, &parse_path("connector.x.stiffness").unwrap(), &ParamValue::Num(1.0), false).unwrap_err();
        assert!(err.contains("no connector 'x'"), "{err}");
        let err = apply(&mut t, &parse_path("connector.c.stiffness[9]").unwrap(), &ParamValue::Num(1.0), false).unwrap_err();
        assert!(err.contains("has 2 entries"), "{err}");
        assert!(parse_path("bogus.x").unwrap_err().contains("unknown section"));
        assert!(parse_path("connector.c.name").is_err());
    }
}
