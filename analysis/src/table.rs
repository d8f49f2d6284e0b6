//! The aligned plain-text tables the reports print (`comfy-table`, no borders, like `swarm list`).

use comfy_table::{presets, CellAlignment, ContentArrangement, Table};

/// A borderless table with `header`, as wide as its content.
pub(crate) fn new<T: Into<comfy_table::Cell>>(header: impl IntoIterator<Item = T>) -> Table {
    let mut t = Table::new();
    t.load_preset(presets::NOTHING).set_content_arrangement(ContentArrangement::Disabled).set_header(header);
    t
}

/// `t` as text, one line per row without trailing blanks; the columns in `right` (numbers)
/// aligned right.
pub(crate) fn render(mut t: Table, right: impl std::ops::RangeBounds<usize>) -> String {
    for (i, c) in t.column_iter_mut().enumerate() {
        if right.contains(&i) {
            c.set_cell_alignment(CellAlignment::Right);
        }
    }
    t.lines().map(|l| l.trim_end().to_string() + "\n").collect()
}
