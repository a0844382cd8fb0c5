//! ROS name rules: name tokens, namespaces, topic names, their expansion to fully qualified
//! names, and the node-name patterns of params files.

use super::args::Remap;

/// A name token: `[A-Za-z_][A-Za-z0-9_]*`.
pub(super) fn valid_token(s: &str) -> bool {
    let mut chars = s.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// A namespace: `/`, or absolute tokens separated by `/` (a trailing `/` allowed).
pub(super) fn valid_namespace(s: &str) -> bool {
    s == "/"
        || s.strip_prefix('/')
            .is_some_and(|rest| rest.trim_end_matches('/').split('/').all(valid_token))
}

/// A topic name: tokens separated by `/`, optionally absolute or starting with `~`.
pub(super) fn valid_name(s: &str) -> bool {
    let rest = s
        .strip_prefix("~/")
        .or_else(|| s.strip_prefix('/'))
        .unwrap_or(s);
    s == "~" || (!rest.is_empty() && rest.split('/').all(valid_token))
}

/// The fully qualified name of `name` in the absolute `namespace`: `/name` or `/ns/name`.
pub(super) fn fully_qualified(namespace: &str, name: &str) -> String {
    if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    }
}

/// The fully qualified form of topic `name` in `namespace` for node `node`: absolute names
/// stay, `~` stands for the node's fully qualified name, relative names go into `namespace`.
pub(super) fn expand_name(name: &str, namespace: &str, node: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix('~') {
        format!("{}{rest}", fully_qualified(namespace, node))
    } else {
        fully_qualified(namespace, name)
    }
}

/// The fully qualified name of topic or service `name` for node `node` in `namespace`: a
/// relative name is put in the namespace, `~` stands for the node's own name, and the first
/// matching rule of `remaps` (compared after the same expansion; a rule naming another node
/// skipped) replaces it.
pub(super) fn resolve_name(name: &str, namespace: &str, node: &str, remaps: &[Remap]) -> String {
    let expanded = expand_name(name, namespace, node);
    for rule in remaps {
        if rule.node.as_deref().is_some_and(|n| n != node) {
            continue;
        }
        if expand_name(&rule.from, namespace, node) == expanded {
            return expand_name(&rule.to, namespace, node);
        }
    }
    expanded
}

/// Whether params-file key `pattern` (tokens joined with `/`, `*` = one token, `**` = any
/// number) names the node `fqn`.
pub(super) fn node_pattern_matches(pattern: &str, fqn: &str) -> bool {
    fn matches(pat: &[&str], name: &[&str]) -> bool {
        match pat.split_first() {
            None => name.is_empty(),
            Some((&"**", rest)) => (0..=name.len()).any(|k| matches(rest, &name[k..])),
            Some((&p, rest)) => {
                !name.is_empty() && (p == "*" || p == name[0]) && matches(rest, &name[1..])
            }
        }
    }
    let pat: Vec<&str> = pattern.split('/').filter(|t| !t.is_empty()).collect();
    let name: Vec<&str> = fqn.split('/').filter(|t| !t.is_empty()).collect();
    matches(&pat, &name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_namespaces_and_topic_names() {
        assert!(
            valid_token("_a9") && !valid_token("9a") && !valid_token("") && !valid_token("a-b")
        );
        assert!(valid_namespace("/") && valid_namespace("/a/b") && valid_namespace("/a/"));
        assert!(!valid_namespace("a") && !valid_namespace("/a//b") && !valid_namespace(""));
        assert!(valid_name("~") && valid_name("~/x") && valid_name("/a/b") && valid_name("a"));
        assert!(!valid_name("/") && !valid_name("a b") && !valid_name("a/"));
    }

    #[test]
    fn expansion_puts_relative_names_in_the_namespace_and_tilde_on_the_node() {
        assert_eq!(expand_name("scan", "/", "probmap"), "/scan");
        assert_eq!(expand_name("scan", "/r1", "probmap"), "/r1/scan");
        assert_eq!(expand_name("/scan", "/r1", "probmap"), "/scan");
        assert_eq!(expand_name("~/x", "/r1", "probmap"), "/r1/probmap/x");
        assert_eq!(expand_name("~", "/", "probmap"), "/probmap");
    }

    #[test]
    fn node_patterns_match_one_or_any_number_of_tokens() {
        for (pattern, fqn, want) in [
            ("probmap", "/probmap", true),
            ("/probmap", "/probmap", true),
            ("probmap", "/ns/probmap", false),
            ("**", "/ns/probmap", true),
            ("/**", "/probmap", true),
            ("*", "/probmap", true),
            ("*", "/ns/probmap", false),
            ("/*/probmap", "/ns/probmap", true),
            ("/**/probmap", "/a/b/probmap", true),
            ("/**/probmap", "/a/b/other", false),
            ("ns/probmap", "/ns/probmap", true),
        ] {
            assert_eq!(
                node_pattern_matches(pattern, fqn),
                want,
                "{pattern} vs {fqn}"
            );
        }
    }
}
