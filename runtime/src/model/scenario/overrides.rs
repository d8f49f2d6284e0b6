//! Generic overrides: `--set key=value` with a dotted path into the scenario (`controller.k4=0.5`,
//! `robots=10`, `noise.enabled=false`), and partial scenario files that start from another
//! scenario with `base = "paper-sim"` (or a path) and change only what they list.
//!
//! Both work on the scenario's TOML form, so every field is reachable by the name it has in a
//! scenario file, and the result goes through the same typed parsing (unknown keys and wrong
//! types are errors naming the key); the numbers are validated later by `prepare` like any file.

use toml::Value;

use super::{err, Scenario, ScenarioError};

/// How deep `base = …` may chain before it counts as a cycle.
const MAX_BASE_DEPTH: usize = 8;

/// Fields of which a scenario sets one: (table, one field, the other). An override that sets
/// one of them replaces the other as well (`half_width_profile` over a base with `half_width`
/// makes the tube's width that profile), instead of leaving both set.
const ALTERNATIVES: [(&str, &str, &str); 1] = [("tube", "half_width", "half_width_profile")];

/// Removes from `root` the alternative of `table.field` (if it has one): an override sets it.
fn drop_alternative(root: &mut Value, table: &str, field: &str) {
    for (t, a, b) in ALTERNATIVES.into_iter().filter(|(t, ..)| *t == table) {
        let other = match field {
            f if f == a => b,
            f if f == b => a,
            _ => continue,
        };
        if let Some(Value::Table(base)) = root.get_mut(t) {
            base.remove(other);
        }
    }
}

/// Removes from `root` the alternative of every field that the override `over` sets (unless it
/// sets both: then the scenario is refused as it reads).
fn drop_alternatives(root: &mut Value, over: &toml::Table) {
    for (table, a, b) in ALTERNATIVES {
        let Some(Value::Table(set)) = over.get(table) else { continue };
        for (field, other) in [(a, b), (b, a)] {
            if set.contains_key(field) && !set.contains_key(other) {
                drop_alternative(root, table, field);
            }
        }
    }
}

/// One `key=value` assignment: a dotted path and a TOML value.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Dotted path into the scenario, e.g. `controller.k4`.
    pub key: String,
    /// The value as TOML (`0.5`, `10`, `true`, `"robust"`, `[1, 2]`); a bare word is a string.
    pub value: Value,
}

impl std::str::FromStr for Assignment {
    type Err = ScenarioError;
    /// Parses `key=value`; the value is TOML, or a string if it does not parse as TOML.
    fn from_str(s: &str) -> Result<Self, ScenarioError> {
        let (key, raw) = s.split_once('=').ok_or_else(|| err(s, "expected KEY=VALUE, e.g. controller.k4=0.5"))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(err(s, "the key must be a dotted path such as controller.k4"));
        }
        Ok(Assignment { key: key.to_string(), value: parse_value(raw.trim()) })
    }
}

impl std::fmt::Display for Assignment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.value {
            Value::String(s) => write!(f, "{}={s}", self.key),
            v => write!(f, "{}={v}", self.key),
        }
    }
}

/// A command-line value as TOML: numbers, booleans, arrays and quoted strings as TOML, anything
/// else as a bare string.
pub fn parse_value(raw: &str) -> Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| Value::String(raw.to_string())),
        Err(_) => Value::String(raw.to_string()),
    }
}

impl Scenario {
    /// Applies `key=value` assignments in order. A key that names no field, or a value of the
    /// wrong type, is an error naming the key.
    pub fn apply_sets(&mut self, sets: &[Assignment]) -> Result<(), ScenarioError> {
        if sets.is_empty() {
            return Ok(());
        }
        let mut root = Value::try_from(&*self).map_err(|e| err("scenario", e.to_string()))?;
        let mut out = self.clone();
        for a in sets {
            if let Some((table, field)) = a.key.split_once('.') {
                drop_alternative(&mut root, table, field);
            }
            set_path(&mut root, &a.key, a.value.clone())?;
            out = from_value(root.clone(), &a.key)?;
        }
        *self = out;
        Ok(())
    }

    /// Parses a scenario file's text; a file with `base = "NAME-OR-PATH"` starts from that
    /// scenario and overrides what it lists (tables merge key by key, other values replace; a
    /// field that has an alternative replaces it, see [`ALTERNATIVES`]).
    pub fn from_toml_with_base(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        resolve(text, origin, 0)
    }
}

fn resolve(text: &str, origin: &str, depth: usize) -> Result<Scenario, ScenarioError> {
    let table: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(_) => return Scenario::from_toml_str(text, origin),
    };
    let Some(base) = table.get("base") else {
        return Scenario::from_toml_str(text, origin);
    };
    let Value::String(base) = base else {
        return Err(err(format!("{origin}: base"), "must be a scenario name or path (a string)"));
    };
    if depth >= MAX_BASE_DEPTH {
        return Err(err(format!("{origin}: base"), format!("more than {MAX_BASE_DEPTH} levels of `base` (a cycle?)")));
    }
    let base_sc = load_base(base, origin, depth)?;
    let mut root = Value::try_from(&base_sc).map_err(|e| err(origin, e.to_string()))?;
    let mut overlay = table.clone();
    overlay.remove("base");
    if !overlay.contains_key("name") {
        // a partial file is its own scenario: named after its file, not its base
        overlay.insert("name".into(), Value::String(name_of_file(origin)));
    }
    drop_alternatives(&mut root, &overlay);
    merge(&mut root, Value::Table(overlay));
    from_value(root, origin)
}

/// A scenario name ([`super::check_name`]) from a file's path: its stem, every other character
/// than ASCII letters, digits, `_`, `-` and `.` made `_`, no leading `.`, at most
/// [`super::MAX_NAME_LEN`] bytes; `scenario` if nothing is left.
fn name_of_file(path: &str) -> String {
    let stem = std::path::Path::new(path).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let clean: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') { c } else { '_' })
        .skip_while(|c| *c == '.')
        .take(super::MAX_NAME_LEN)
        .collect();
    if clean.is_empty() {
        "scenario".into()
    } else {
        clean
    }
}

fn load_base(base: &str, origin: &str, depth: usize) -> Result<Scenario, ScenarioError> {
    if let Some(s) = Scenario::builtin(base) {
        return Ok(s);
    }
    let dir = std::path::Path::new(origin).parent().unwrap_or(std::path::Path::new("."));
    let path = dir.join(base);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        err(format!("{origin}: base"), format!("`{base}` is no built-in scenario and cannot be read: {e}"))
    })?;
    resolve(&text, &path.display().to_string(), depth + 1)
}

/// Overlays `over` on `into`: tables merge recursively, anything else replaces.
fn merge(into: &mut Value, over: Value) {
    match (into, over) {
        (Value::Table(a), Value::Table(b)) => {
            for (k, v) in b {
                match a.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        a.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// Sets the value at a dotted path; an integer given for a float field becomes a float.
fn set_path(root: &mut Value, key: &str, value: Value) -> Result<(), ScenarioError> {
    let mut node = root;
    let parts: Vec<&str> = key.split('.').collect();
    for (depth, part) in parts.iter().enumerate() {
        let here = parts[..=depth].join(".");
        let Value::Table(t) = node else {
            return Err(err(key, format!("`{}` is not a table", parts[..depth].join("."))));
        };
        if depth + 1 == parts.len() {
            let value = match (t.get(*part), value) {
                (Some(Value::Float(_)), Value::Integer(i)) => Value::Float(i as f64),
                (_, v) => v,
            };
            t.insert(part.to_string(), value);
            return Ok(());
        }
        node = t.entry(part.to_string()).or_insert_with(|| Value::Table(toml::Table::new()));
        if !node.is_table() {
            return Err(err(key, format!("`{here}` is a value, not a table")));
        }
    }
    Ok(())
}

fn from_value(v: Value, origin: &str) -> Result<Scenario, ScenarioError> {
    v.try_into::<Scenario>().map_err(|e| err(origin, e.message().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(s: &str) -> Assignment {
        s.parse().unwrap()
    }

    #[test]
    fn sets_numbers_booleans_and_names_by_dotted_path() {
        let mut sc = Scenario::paper_sim();
        sc.apply_sets(&[
            set("controller.k4=0.5"),
            set("robots=10"),
            set("noise.enabled=false"),
            set("controller.kind=original"),
        ])
        .unwrap();
        assert_eq!(sc.controller.k4, 0.5);
        assert_eq!(sc.robots, 10);
        assert!(!sc.noise.enabled);
        assert_eq!(sc.controller.kind, super::super::ControllerKind::Original);
        sc.apply_sets(&[set("controller.k_v=5")]).unwrap();
        assert_eq!(sc.controller.k_v, 5.0);
    }

    #[test]
    fn a_half_width_profile_replaces_the_bases_half_width_and_back() {
        let profile = "[[0.0, 1.0], [10.0, 1.0], [13.0, 0.5], [16.0, 0.5], [19.0, 1.0], [27.0, 1.0]]";
        let text = format!("base = \"paper-sim\"\n[tube]\nhalf_width_profile = {profile}\n");
        let sc = Scenario::from_toml_with_base(&text, "narrowing.toml").unwrap();
        assert_eq!(sc.tube.half_width, None);
        assert_eq!(sc.tube.half_width_profile.as_ref().map(Vec::len), Some(6));
        sc.prepare().unwrap();

        assert_eq!(sc.name, "narrowing", "a partial file is named after its file");
        let mut set_sc = Scenario { name: "narrowing".into(), ..Scenario::paper_sim() };
        set_sc.apply_sets(&[set(&format!("tube.half_width_profile={profile}"))]).unwrap();
        assert_eq!(set_sc, sc, "--set does what the partial file does");
        set_sc.apply_sets(&[set("tube.half_width=0.8")]).unwrap();
        assert_eq!((set_sc.tube.half_width, set_sc.tube.half_width_profile.is_none()), (Some(0.8), true));

        // a file that sets both is still refused, naming the tube
        let both = format!("{text}half_width = 1.0\n");
        let e = Scenario::from_toml_with_base(&both, "x.toml").unwrap().prepare().unwrap_err();
        assert!(e.to_string().contains("not both"), "{e}");
    }

    #[test]
    fn a_bad_key_or_type_names_the_key() {
        let mut sc = Scenario::paper_sim();
        let e = sc.apply_sets(&[set("controller.k9=1")]).unwrap_err();
        assert_eq!(e.field, "controller.k9");
        assert!(e.message.contains("k9"), "{e}");
        let e = sc.apply_sets(&[set("robots=many")]).unwrap_err();
        assert_eq!(e.field, "robots");
        let e = sc.apply_sets(&[set("robots.x=1")]).unwrap_err();
        assert_eq!(e.field, "robots.x");
        assert!("controller.k4".parse::<Assignment>().is_err());
        assert!("=1".parse::<Assignment>().is_err());
        assert_eq!(sc, Scenario::paper_sim(), "a failed set leaves the scenario as it was");
    }

    #[test]
    fn a_partial_file_starts_from_its_base() {
        let text = "base = \"paper-sim\"\nrobots = 10\n[controller]\nk4 = 0.5\n";
        let sc = Scenario::from_toml_with_base(text, "x.toml").unwrap();
        let mut want = Scenario::paper_sim();
        want.name = "x".into();
        want.robots = 10;
        want.controller.k4 = 0.5;
        assert_eq!(sc, want);
        let named = Scenario::from_toml_with_base("base = \"paper-sim\"\nname = \"mine\"\n", "x.toml").unwrap();
        assert_eq!(named.name, "mine", "a name the file gives is kept");
        for (path, name) in [
            ("dir/narrow ing.toml", "narrow_ing"),
            ("/a/b/.hidden.toml", "hidden"),
            ("über.toml", "_ber"),
            ("...", "scenario"),
        ] {
            let sc = Scenario::from_toml_with_base("base = \"paper-sim\"\n", path).unwrap();
            assert_eq!(sc.name, name, "{path}");
            assert!(super::super::check_name(&sc.name).is_ok(), "{path}: {}", sc.name);
        }
        let e = Scenario::from_toml_with_base("base = \"nope\"\n", "x.toml").unwrap_err();
        assert!(e.field.contains("base") && e.message.contains("nope"), "{e}");
        let e = Scenario::from_toml_with_base("base = \"robotarium\"\n[controller]\nkx = 1\n", "x.toml").unwrap_err();
        assert!(e.message.contains("kx"), "{e}");
    }
}
