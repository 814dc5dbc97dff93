//! `--ros-args` as rclcpp parses them (ros2-client parses none): remapping rules
//! (`-r from:=to`, `-r node:from:=to`, `__ns`, `__node`), parameters (`-p name:=value`,
//! values in YAML syntax) and parameter files (`--params-file`, the
//! `node: ros__parameters:` layout with `/**` and `*` wildcards), plus `--log-level`.

use std::path::{Path, PathBuf};

use thiserror::Error;
use yaml_rust2::{Yaml, YamlLoader};

#[derive(Debug, Error, PartialEq)]
pub enum RosArgsError {
    #[error("--ros-args: {flag} needs a value")]
    MissingValue { flag: String },
    #[error(
        "--ros-args: unknown flag {0:?} (known: -r/--remap, -p/--param, --params-file, --log-level, -e/--enclave, --disable-rosout-logs, --disable-stdout-logs)"
    )]
    UnknownFlag(String),
    #[error("--ros-args: remapping rule {0:?} is not from:=to")]
    BadRemap(String),
    #[error("--ros-args: parameter {0:?} is not name:=value")]
    BadParam(String),
    #[error("--ros-args: invalid name {name:?}: {why}")]
    BadName { name: String, why: String },
    #[error("parameter file {path}: {why}")]
    ParamsFile { path: PathBuf, why: String },
    #[error("parameter {name}: {why}")]
    BadValue { name: String, why: String },
}

/// A ROS parameter value (the types `rcl_interfaces/ParameterValue` carries).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Int(i64),
    Double(f64),
    String(String),
    BoolArray(Vec<bool>),
    IntArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

impl ParamValue {
    /// A value in YAML syntax, as `-p name:=value` takes it (`true`, `3`, `0.5`,
    /// `[1, 2]`, `hello`, `"3"`).
    pub fn parse_yaml(name: &str, text: &str) -> Result<Self, RosArgsError> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| RosArgsError::BadValue {
            name: name.into(),
            why: e.to_string(),
        })?;
        match docs.first() {
            // `-p name:=` is an empty string, as in rclcpp.
            None => Ok(Self::String(String::new())),
            Some(y) => Self::from_yaml(name, y),
        }
    }

    fn from_yaml(name: &str, y: &Yaml) -> Result<Self, RosArgsError> {
        let bad = |why: &str| RosArgsError::BadValue {
            name: name.into(),
            why: why.into(),
        };
        Ok(match y {
            Yaml::Boolean(b) => Self::Bool(*b),
            Yaml::Integer(i) => Self::Int(*i),
            Yaml::Real(_) => Self::Double(y.as_f64().ok_or_else(|| bad("not a number"))?),
            Yaml::String(s) => Self::String(s.clone()),
            Yaml::Array(items) => {
                if items.is_empty() {
                    return Err(bad("an empty array has no type; give at least one element"));
                }
                let all = |f: fn(&Yaml) -> bool| items.iter().all(f);
                if all(|v| matches!(v, Yaml::Boolean(_))) {
                    Self::BoolArray(items.iter().filter_map(Yaml::as_bool).collect())
                } else if all(|v| matches!(v, Yaml::Integer(_))) {
                    Self::IntArray(items.iter().filter_map(Yaml::as_i64).collect())
                } else if all(|v| matches!(v, Yaml::Integer(_) | Yaml::Real(_))) {
                    Self::DoubleArray(
                        items
                            .iter()
                            .map(|v| v.as_f64().or_else(|| v.as_i64().map(|i| i as f64)))
                            .collect::<Option<Vec<f64>>>()
                            .ok_or_else(|| bad("not a number"))?,
                    )
                } else if all(|v| matches!(v, Yaml::String(_))) {
                    Self::StringArray(
                        items
                            .iter()
                            .filter_map(|v| v.as_str().map(str::to_string))
                            .collect(),
                    )
                } else {
                    return Err(bad("array elements must all be of one type"));
                }
            }
            Yaml::Null => return Err(bad("null is not a parameter value")),
            _ => return Err(bad("not a scalar or an array of scalars")),
        })
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Bool(_) => "bool",
            Self::Int(_) => "integer",
            Self::Double(_) => "double",
            Self::String(_) => "string",
            Self::BoolArray(_) => "bool array",
            Self::IntArray(_) => "integer array",
            Self::DoubleArray(_) => "double array",
            Self::StringArray(_) => "string array",
        }
    }
}

/// One remapping rule, optionally for one node only (`node:from:=to`).
#[derive(Debug, Clone, PartialEq)]
pub struct Remap {
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// Everything after `--ros-args` (up to `--`), in the order given.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    pub remaps: Vec<Remap>,
    /// `-p` values; a later one wins, and they win over parameter files.
    pub params: Vec<(Option<String>, String, ParamValue)>,
    pub params_files: Vec<PathBuf>,
    pub log_level: Option<String>,
    pub disable_rosout: bool,
    pub disable_stdout: bool,
}

/// Splits a command line into the program's own arguments and the ROS arguments
/// (`--ros-args ... [--]`, possibly several sections).
pub fn split(args: impl IntoIterator<Item = String>) -> (Vec<String>, Vec<String>) {
    let (mut own, mut ros) = (Vec::new(), Vec::new());
    let mut in_ros = false;
    for a in args {
        if a == "--ros-args" {
            in_ros = true;
        } else if in_ros && a == "--" {
            in_ros = false;
        } else if in_ros {
            ros.push(a);
        } else {
            own.push(a);
        }
    }
    (own, ros)
}

impl RosArgs {
    /// Parses the arguments of the `--ros-args` sections (without the markers).
    pub fn parse(args: &[String]) -> Result<Self, RosArgsError> {
        let mut out = Self::default();
        let mut it = args.iter();
        while let Some(flag) = it.next() {
            let mut value = || {
                it.next()
                    .cloned()
                    .ok_or_else(|| RosArgsError::MissingValue { flag: flag.clone() })
            };
            match flag.as_str() {
                "-r" | "--remap" => out.remaps.push(parse_remap(&value()?)?),
                "-p" | "--param" => {
                    let v = value()?;
                    let (lhs, text) = v
                        .split_once(":=")
                        .ok_or_else(|| RosArgsError::BadParam(v.clone()))?;
                    let (node, name) = match lhs.split_once(':') {
                        Some((n, p)) => (Some(n.to_string()), p.to_string()),
                        None => (None, lhs.to_string()),
                    };
                    if name.is_empty() {
                        return Err(RosArgsError::BadParam(v.clone()));
                    }
                    let pv = ParamValue::parse_yaml(&name, text)?;
                    out.params.push((node, name, pv));
                }
                "--params-file" => out.params_files.push(PathBuf::from(value()?)),
                "--log-level" => {
                    let v = value()?;
                    // `--log-level name:=level` sets one logger; ours is the node's.
                    let level = v.rsplit_once(":=").map_or(v.as_str(), |(_, l)| l);
                    out.log_level = Some(level.to_ascii_lowercase());
                }
                "-e" | "--enclave" => {
                    value()?;
                }
                "--disable-rosout-logs" => out.disable_rosout = true,
                "--disable-stdout-logs" => out.disable_stdout = true,
                "--enable-rosout-logs" => out.disable_rosout = false,
                "--enable-stdout-logs" => out.disable_stdout = false,
                other => return Err(RosArgsError::UnknownFlag(other.to_string())),
            }
        }
        Ok(out)
    }

    /// The node's name and namespace after `__node` and `__ns` rules.
    pub fn node_identity(
        &self,
        name: &str,
        namespace: &str,
    ) -> Result<(String, String), RosArgsError> {
        let mut node = name.to_string();
        let mut ns = namespace.to_string();
        for r in &self.remaps {
            if r.node.as_deref().is_some_and(|n| n != name) {
                continue;
            }
            match r.from.as_str() {
                "__node" | "__name" => node = r.to.clone(),
                "__ns" => ns = r.to.clone(),
                _ => {}
            }
        }
        check_base_name(&node)?;
        let ns = normalise_namespace(&ns)?;
        Ok((node, ns))
    }

    /// The topic a name in the code resolves to: expanded against the node's namespace
    /// (and `~` against the node), then the first matching remapping rule applied.
    pub fn resolve_topic(
        &self,
        name: &str,
        node: &str,
        namespace: &str,
    ) -> Result<String, RosArgsError> {
        let expanded = expand(name, node, namespace)?;
        for r in &self.remaps {
            if r.from.starts_with("__") || r.node.as_deref().is_some_and(|n| n != node) {
                continue;
            }
            if expand(&r.from, node, namespace)? == expanded {
                return expand(&r.to, node, namespace);
            }
        }
        Ok(expanded)
    }

    /// Parameter values for this node: the files in order (`/**` and wildcard keys
    /// first as they appear), then the `-p` values.
    pub fn parameters(
        &self,
        node: &str,
        namespace: &str,
    ) -> Result<Vec<(String, ParamValue)>, RosArgsError> {
        let fqn = fully_qualified(node, namespace);
        let mut out = Vec::new();
        for f in &self.params_files {
            out.extend(params_file(f, &fqn)?);
        }
        for (n, name, v) in &self.params {
            if n.as_deref().is_none_or(|n| n == node || n == fqn) {
                out.push((name.clone(), v.clone()));
            }
        }
        Ok(out)
    }
}

fn parse_remap(rule: &str) -> Result<Remap, RosArgsError> {
    let (lhs, to) = rule
        .split_once(":=")
        .ok_or_else(|| RosArgsError::BadRemap(rule.to_string()))?;
    // `node:from` names a node; a `from` of its own never contains ':'.
    let (node, from) = match lhs.split_once(':') {
        Some((n, f)) => (Some(n.to_string()), f.to_string()),
        None => (None, lhs.to_string()),
    };
    if from.is_empty() || (to.is_empty() && from != "__ns") {
        return Err(RosArgsError::BadRemap(rule.to_string()));
    }
    Ok(Remap {
        node,
        from,
        to: to.to_string(),
    })
}

fn bad_name(name: &str, why: &str) -> RosArgsError {
    RosArgsError::BadName {
        name: name.into(),
        why: why.into(),
    }
}

fn check_base_name(node: &str) -> Result<(), RosArgsError> {
    let ok_start = node
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    if !ok_start || !node.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(bad_name(
            node,
            "a node name is letters, digits and '_', not starting with a digit",
        ));
    }
    Ok(())
}

fn check_tokens(name: &str, full: &str) -> Result<(), RosArgsError> {
    for tok in full.split('/').filter(|t| !t.is_empty()) {
        if tok.starts_with(|c: char| c.is_ascii_digit())
            || !tok.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(bad_name(
                name,
                "each part is letters, digits and '_', not starting with a digit",
            ));
        }
    }
    if full.contains("//") || (full.len() > 1 && full.ends_with('/')) {
        return Err(bad_name(name, "empty part"));
    }
    Ok(())
}

fn normalise_namespace(ns: &str) -> Result<String, RosArgsError> {
    let ns = if ns.starts_with('/') {
        ns.to_string()
    } else {
        format!("/{ns}")
    };
    let ns = if ns.len() > 1 {
        ns.trim_end_matches('/').to_string()
    } else {
        ns
    };
    check_tokens(&ns, &ns)?;
    Ok(ns)
}

pub fn fully_qualified(node: &str, namespace: &str) -> String {
    if namespace == "/" {
        format!("/{node}")
    } else {
        format!("{namespace}/{node}")
    }
}

/// Expands a topic name: absolute stays, `~` is the node, relative joins the namespace.
pub fn expand(name: &str, node: &str, namespace: &str) -> Result<String, RosArgsError> {
    if name.is_empty() {
        return Err(bad_name(name, "empty"));
    }
    let full = if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix('~') {
        let base = fully_qualified(node, namespace);
        match rest.strip_prefix('/') {
            Some(r) => format!("{base}/{r}"),
            None if rest.is_empty() => base,
            None => return Err(bad_name(name, "'~' must be followed by '/'")),
        }
    } else if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    };
    check_tokens(name, &full)?;
    Ok(full)
}

/// Does a parameter-file key (`/**`, `node`, `/ns/node`, `/**/node`, `/*/node`) match
/// a node's fully qualified name?
pub fn key_matches(key: &str, fqn: &str) -> bool {
    let key = if key.starts_with('/') {
        key.to_string()
    } else {
        format!("/{key}")
    };
    let k: Vec<&str> = key.split('/').skip(1).collect();
    let f: Vec<&str> = fqn.split('/').skip(1).collect();
    fn m(k: &[&str], f: &[&str]) -> bool {
        match (k.first(), f.first()) {
            (None, None) => true,
            (Some(&"**"), _) => m(&k[1..], f) || (!f.is_empty() && m(k, &f[1..])),
            (Some(a), Some(b)) => (*a == "*" || a == b) && m(&k[1..], &f[1..]),
            _ => false,
        }
    }
    m(&k, &f)
}

fn params_file(path: &Path, fqn: &str) -> Result<Vec<(String, ParamValue)>, RosArgsError> {
    let err = |why: String| RosArgsError::ParamsFile {
        path: path.to_path_buf(),
        why,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let docs = YamlLoader::load_from_str(&text).map_err(|e| err(e.to_string()))?;
    let Some(Yaml::Hash(top)) = docs.first() else {
        return Err(err(
            "expected a mapping of node names to ros__parameters".into()
        ));
    };
    let mut out = Vec::new();
    for (key, body) in top {
        let key = key
            .as_str()
            .ok_or_else(|| err(format!("node key {key:?} is not a string")))?;
        let Yaml::Hash(body) = body else {
            return Err(err(format!("{key}: expected ros__parameters under it")));
        };
        let params = body
            .get(&Yaml::String("ros__parameters".into()))
            .ok_or_else(|| err(format!("{key}: no ros__parameters key")))?;
        if let Some(other) = body.keys().find(|k| k.as_str() != Some("ros__parameters")) {
            return Err(err(format!(
                "{key}: unexpected key {other:?} beside ros__parameters"
            )));
        }
        if !key_matches(key, fqn) {
            continue;
        }
        flatten(key, "", params, &mut out).map_err(|e| err(e.to_string()))?;
    }
    Ok(out)
}

/// Nested mappings are dotted names, as rcl reads them (`a: {b: 1}` is `a.b`).
fn flatten(
    key: &str,
    prefix: &str,
    y: &Yaml,
    out: &mut Vec<(String, ParamValue)>,
) -> Result<(), RosArgsError> {
    let Yaml::Hash(h) = y else {
        return Err(RosArgsError::BadValue {
            name: key.into(),
            why: "ros__parameters must be a mapping".into(),
        });
    };
    for (k, v) in h {
        let k = k.as_str().ok_or_else(|| RosArgsError::BadValue {
            name: format!("{key}.{prefix}"),
            why: format!("parameter name {k:?} is not a string"),
        })?;
        let name = if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        };
        if matches!(v, Yaml::Hash(_)) {
            flatten(key, &name, v, out)?;
        } else {
            out.push((name.clone(), ParamValue::from_yaml(&name, v)?));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn split_sections() {
        let (own, ros) = split(strings(&[
            "node",
            "--models",
            "m",
            "--ros-args",
            "-r",
            "a:=b",
            "--",
            "--x",
            "--ros-args",
            "-p",
            "q:=1",
        ]));
        assert_eq!(own, strings(&["node", "--models", "m", "--x"]));
        assert_eq!(ros, strings(&["-r", "a:=b", "-p", "q:=1"]));
    }

    #[test]
    fn remaps_name_and_namespace() {
        let a = RosArgs::parse(&strings(&[
            "-r",
            "__ns:=/hsrb",
            "-r",
            "__node:=placer",
            "-r",
            "instruction:=/speech/text",
            "-r",
            "other_node:context:=/nope",
            "--remap",
            "~/capture:=capture_cmd",
        ]))
        .unwrap();
        let (node, ns) = a.node_identity("target_area_node", "/").unwrap();
        assert_eq!((node.as_str(), ns.as_str()), ("placer", "/hsrb"));
        assert_eq!(
            a.resolve_topic("instruction", &node, &ns).unwrap(),
            "/speech/text"
        );
        // A rule for another node is not ours.
        assert_eq!(
            a.resolve_topic("context", &node, &ns).unwrap(),
            "/hsrb/context"
        );
        assert_eq!(
            a.resolve_topic("~/capture", &node, &ns).unwrap(),
            "/hsrb/capture_cmd"
        );
        assert_eq!(
            a.resolve_topic("/joint_states", &node, &ns).unwrap(),
            "/joint_states"
        );
    }

    #[test]
    fn parameters_typed_as_yaml() {
        let a = RosArgs::parse(&strings(&[
            "-p",
            "use_sim_time:=true",
            "-p",
            "n:=3",
            "-p",
            "x:=0.5",
            "-p",
            "s:=hello world",
            "-p",
            "q:=\"3\"",
            "-p",
            "arr:=[1, 2.5]",
            "-p",
            "names:=[a, b]",
            "-p",
            "mynode:only:=1",
            "-p",
            "elsewhere:no:=1",
        ]))
        .unwrap();
        let p = a.parameters("mynode", "/").unwrap();
        assert_eq!(
            p,
            vec![
                ("use_sim_time".into(), ParamValue::Bool(true)),
                ("n".into(), ParamValue::Int(3)),
                ("x".into(), ParamValue::Double(0.5)),
                ("s".into(), ParamValue::String("hello world".into())),
                ("q".into(), ParamValue::String("3".into())),
                ("arr".into(), ParamValue::DoubleArray(vec![1.0, 2.5])),
                (
                    "names".into(),
                    ParamValue::StringArray(vec!["a".into(), "b".into()])
                ),
                ("only".into(), ParamValue::Int(1)),
            ]
        );
    }

    #[test]
    fn bad_arguments_are_named() {
        let e = |v: &[&str]| RosArgs::parse(&strings(v)).unwrap_err();
        assert_eq!(e(&["-r"]), RosArgsError::MissingValue { flag: "-r".into() });
        assert_eq!(
            e(&["-r", "nothing"]),
            RosArgsError::BadRemap("nothing".into())
        );
        assert_eq!(e(&["-p", "x=1"]), RosArgsError::BadParam("x=1".into()));
        assert_eq!(
            e(&["--frobnicate"]),
            RosArgsError::UnknownFlag("--frobnicate".into())
        );
        assert!(matches!(
            e(&["-p", "x:=[1, a]"]),
            RosArgsError::BadValue { .. }
        ));
        let a = RosArgs::parse(&strings(&["-r", "__node:=9lives"])).unwrap();
        assert!(matches!(
            a.node_identity("n", "/"),
            Err(RosArgsError::BadName { .. })
        ));
        let a = RosArgs::default();
        assert!(a.resolve_topic("bad name", "n", "/").is_err());
        assert!(a.resolve_topic("~x", "n", "/").is_err());
    }

    #[test]
    fn wildcard_keys() {
        assert!(key_matches("/**", "/a/b/node"));
        assert!(key_matches("node", "/node"));
        assert!(!key_matches("node", "/ns/node"));
        assert!(key_matches("/ns/node", "/ns/node"));
        assert!(key_matches("/*/node", "/ns/node"));
        assert!(!key_matches("/*/node", "/node"));
        assert!(key_matches("/**/node", "/node"));
        assert!(key_matches("/**/node", "/a/b/node"));
        assert!(!key_matches("/**/other", "/a/b/node"));
    }

    #[test]
    fn params_file_layout() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    use_sim_time: true\n    capture:\n      pan_tolerance: 0.1\n\
             /hsrb/placer:\n  ros__parameters:\n    areas_file: a.toml\n\
             other:\n  ros__parameters:\n    areas_file: wrong.toml\n",
        )
        .unwrap();
        let a = RosArgs::parse(&strings(&[
            "--params-file",
            f.to_str().unwrap(),
            "-p",
            "use_sim_time:=false",
        ]))
        .unwrap();
        let p = a.parameters("placer", "/hsrb").unwrap();
        assert_eq!(
            p,
            vec![
                ("use_sim_time".into(), ParamValue::Bool(true)),
                ("capture.pan_tolerance".into(), ParamValue::Double(0.1)),
                ("areas_file".into(), ParamValue::String("a.toml".into())),
                ("use_sim_time".into(), ParamValue::Bool(false)),
            ]
        );
        std::fs::write(&f, "placer:\n  parameters:\n    x: 1\n").unwrap();
        let e = a.parameters("placer", "/").unwrap_err();
        assert!(e.to_string().contains("no ros__parameters"), "{e}");
        let a = RosArgs::parse(&strings(&["--params-file", "/nonexistent.yaml"])).unwrap();
        assert!(
            a.parameters("placer", "/")
                .unwrap_err()
                .to_string()
                .contains("/nonexistent.yaml")
        );
    }
}
