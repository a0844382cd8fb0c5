//! The `--help` text and the README's parameter table, both rendered from the declaration
//! table.
//!
//! README.md holds [`markdown_table`] between the lines `<!-- parameters:begin -->` and
//! `<!-- parameters:end -->`; a test fails when the two differ, and the ignored test
//! `write_readme_parameters` rewrites the README's copy
//! (`cargo test --release --lib -- --ignored write_readme_parameters`).

use super::declare::{Declaration, Spec, PARAMETERS, PROBMAP_NODE};
use super::vehicles::template_rows;

/// The `--help` text: what the node does, how to call it, every parameter with its default.
pub fn help_text() -> String {
    let mut s = String::new();
    s.push_str(
        "probmap_node: a probability map of an environment with moving, indistinguishable\n\
         obstacles (Jun & D'Andrea), as a ROS 2 node.\n\n\
         It subscribes `pose` (geometry_msgs/PoseStamped, the vehicle) and `detections`\n\
         (geometry_msgs/PoseArray, one sensor scan; empty = looked, saw nothing), predicts every\n\
         obstacle's belief every `dt`, applies each scan with data association, and publishes\n\
         `probability_map` (nav_msgs/OccupancyGrid, 100 * Map_T), `probability_map_raw`,\n\
         `beliefs/obstacle_<i>`, `beliefs_raw`, `association` and `/diagnostics`\n\
         (diagnostic_msgs/DiagnosticArray) and `obstacles` (visualization_msgs/MarkerArray).\n\
         With `vehicles: [a, b]` each vehicle has its own `a/pose` and `a/detections` (frame\n\
         `a/base_link`), all feeding the one map.\n\n\
         Usage:\n  probmap_node [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE]...\n\
         \x20              [-r FROM:=TO]... [-r __node:=NAME] [-r __ns:=/NS] [--log-level LEVEL]]\n\n\
         A params file is ROS 2 parameter YAML (`probmap:` or `/**:`, then `ros__parameters:`;\n\
         nested keys join with dots). Later -p and params files override earlier ones. A double\n\
         parameter also accepts an integer.\n\nParameters:\n",
    );
    s.push_str(&parameters_help(PARAMETERS));
    s.push_str(&vehicle_help());
    s
}

/// The per-vehicle parameters in `--help`, after the table's: each `vehicles.<name>.sensor.*`
/// once, with its `sensor.*` twin's type and allowed values.
fn vehicle_help() -> String {
    let mut s =
        String::from("\nPer vehicle, for each name in vehicles (default: the sensor.* value):\n");
    let rows = template_rows(&PROBMAP_NODE);
    let width = rows.iter().map(|(name, _)| name.len()).max().unwrap_or(0);
    for (name, d) in rows {
        let unit = if d.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", d.unit)
        };
        s.push_str(&format!(
            "  {name:width$}  {}{unit} = the {} value; allowed: {}\n",
            d.spec.type_name(),
            d.name,
            d.spec.allowed(),
        ));
    }
    s
}

/// The `Parameters:` part of a `--help` text: every declaration with its default, the names
/// in one column.
pub(super) fn parameters_help(declarations: &[Declaration]) -> String {
    let width = declarations.iter().map(|d| d.name.len()).max().unwrap_or(0);
    declarations.iter().map(|d| help_entry(d, width)).collect()
}

/// Two lines of `--help` for one parameter, its name padded to `width`:
/// `  dt  double = 0.5 s; allowed: (0.0, inf)`, then its description.
fn help_entry(d: &Declaration, width: usize) -> String {
    let unit = if d.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", d.unit)
    };
    format!(
        "  {:width$}  {} = {}{unit}; allowed: {}\n  {:width$}  {}\n",
        d.name,
        d.spec.type_name(),
        d.spec.default_text(),
        d.spec.allowed(),
        "",
        d.description,
    )
}

/// The parameter table of the README in GitHub markdown, one row per declared parameter:
/// name, type, default with unit, allowed values, meaning (an addition beyond
/// docs/INTERFACE.md marked so).
pub fn markdown_table() -> String {
    let mut s = markdown_rows(PARAMETERS);
    for (name, d) in template_rows(&PROBMAP_NODE) {
        let unit = if d.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", markdown_text(d.unit))
        };
        s.push_str(&format!(
            "| `{name}` | {} | as `{}` | {} | That vehicle's own {}{unit} |\n",
            d.spec.type_name(),
            d.name,
            markdown_text(&d.spec.allowed()),
            d.name,
        ));
    }
    s
}

/// The table of `declarations`, header first.
pub(super) fn markdown_rows(declarations: &[Declaration]) -> String {
    let mut s =
        String::from("| name | type | default | allowed | meaning |\n|---|---|---|---|---|\n");
    for d in declarations {
        let beyond = if d.beyond_interface {
            "*beyond INTERFACE.md*: "
        } else {
            ""
        };
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {beyond}{} |\n",
            d.name,
            d.spec.type_name(),
            markdown_default(d),
            markdown_text(&d.spec.allowed()),
            markdown_text(d.description),
        ));
    }
    s
}

/// The default with its unit; a text (or list of texts) as code, as it is typed.
fn markdown_default(d: &Declaration) -> String {
    let value = match d.spec {
        Spec::Text { .. } | Spec::TextArray { .. } => format!("`{}`", d.spec.default_text()),
        _ => d.spec.default_text(),
    };
    if d.unit.is_empty() {
        value
    } else {
        format!("{value} {}", markdown_text(d.unit))
    }
}

/// Plain text as a table cell shows it: `|` would end the cell, `*` start emphasis, `<` a tag.
fn markdown_text(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        if matches!(c, '\\' | '|' | '*' | '<' | '`') {
            s.push('\\');
        }
        s.push(c);
    }
    s
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::super::testing::{HORIZONS, NAMES, SOURCES};
    use super::*;

    /// The line before the parameter table in README.md.
    const README_BEGIN: &str = "<!-- parameters:begin -->";
    /// The line after the parameter table in README.md.
    const README_END: &str = "<!-- parameters:end -->";

    fn readme_path() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("README.md")
    }

    /// `readme` with the text between its [`README_BEGIN`] and [`README_END`] lines replaced by
    /// `table`; `None` when the markers are missing or out of order.
    fn with_readme_table(readme: &str, table: &str) -> Option<String> {
        let begin = readme.find(README_BEGIN)? + README_BEGIN.len();
        let end = begin + readme[begin..].find(README_END)?;
        Some(format!("{}\n{table}{}", &readme[..begin], &readme[end..]))
    }

    #[test]
    fn help_lists_every_parameter_with_its_default() {
        let help = help_text();
        for d in PARAMETERS {
            let line = help
                .lines()
                .find(|l| l.trim_start().starts_with(&format!("{} ", d.name)))
                .unwrap_or_else(|| panic!("{} missing from --help", d.name));
            assert!(line.contains(d.spec.type_name()), "{line}");
            assert!(help.contains(d.description));
        }
        assert!(help.contains("dt") && help.contains("double = 0.5 s; allowed: (0.0, inf)"));
        assert!(help.contains("--params-file"));
    }

    #[test]
    fn a_list_parameter_shows_its_default_and_element_rule() {
        // The description goes under the type, past the name's column.
        let under = |width: usize| " ".repeat(2 + width + 2);
        assert_eq!(
            help_entry(&HORIZONS, 13),
            format!(
                "  test.horizons  double array = [] s; allowed: at most 3, each in (0.0, 30.0]\n\
                 {}Seconds ahead\n",
                under(13)
            )
        );
        assert_eq!(
            help_entry(&NAMES, 12),
            format!(
                "  test.names    string array = [a, b]; allowed: any number, each non-empty\n\
                 {}Names\n",
                under(12)
            )
        );
    }

    #[test]
    fn markdown_rows_escape_cell_text_and_mark_additions_beyond_the_interface() {
        let table = markdown_rows(&[
            HORIZONS,
            SOURCES,
            Declaration {
                name: "x",
                spec: Spec::Text {
                    default: "a",
                    allowed: &["a", "b"],
                },
                unit: "",
                description: "Threshold 1/(2*pi*|R|) of beliefs/obstacle_<i>",
                beyond_interface: false,
            },
        ]);
        assert_eq!(
            table,
            "| name | type | default | allowed | meaning |\n\
             |---|---|---|---|---|\n\
             | `test.horizons` | double array | [] s | at most 3, each in (0.0, 30.0] | Seconds ahead |\n\
             | `test.sources` | string array | `[pose]` | at most 2, each one of pose \\| tf | \
             *beyond INTERFACE.md*: Sources |\n\
             | `x` | string | `a` | a \\| b | Threshold 1/(2\\*pi\\*\\|R\\|) of beliefs/obstacle_\\<i> |\n"
        );
    }

    #[test]
    fn the_readme_table_is_spliced_between_its_markers() {
        let readme = format!("# T\n\n{README_BEGIN}\nold\n{README_END}\n\nafter\n");
        assert_eq!(
            with_readme_table(&readme, "| new |\n").as_deref(),
            Some(format!("# T\n\n{README_BEGIN}\n| new |\n{README_END}\n\nafter\n").as_str())
        );
        assert_eq!(with_readme_table("no markers", "| new |\n"), None);
        let reversed = format!("{README_END}\n{README_BEGIN}\n");
        assert_eq!(with_readme_table(&reversed, "| new |\n"), None);
    }

    /// README.md's parameter table is the declarations' (one row per parameter, its default,
    /// range and meaning): a parameter added, removed or changed in `PARAMETERS` without the
    /// README, or the README edited by hand, fails here.
    #[test]
    fn readme_parameter_table_is_rendered_from_the_declarations() {
        let readme = std::fs::read_to_string(readme_path()).unwrap();
        let expected = with_readme_table(&readme, &markdown_table())
            .expect("README.md has the parameters:begin and parameters:end markers, in order");
        if let Some((line, (have, want))) = readme
            .lines()
            .zip(expected.lines())
            .enumerate()
            .find(|(_, (have, want))| have != want)
        {
            panic!(
                "README.md line {} differs from the declarations:\n  README: {have}\n  \
                 wanted: {want}\nrewrite it with \
                 `cargo test --release --lib -- --ignored write_readme_parameters`",
                line + 1
            );
        }
        assert_eq!(readme, expected, "README.md's table has rows more or fewer");
    }

    /// Rewrites the parameter table of README.md from the declarations.
    #[test]
    #[ignore = "rewrites README.md; run after changing a declaration"]
    fn write_readme_parameters() {
        let path = readme_path();
        let readme = std::fs::read_to_string(&path).unwrap();
        let updated = with_readme_table(&readme, &markdown_table())
            .expect("README.md has the parameters:begin and parameters:end markers, in order");
        std::fs::write(&path, updated).unwrap();
    }
}
