//! `docs/contracts.md` documents every shared-memory type byte for byte, so a program in
//! another language can be written from the document alone. This test reads the
//! document's layout tables and checks each one against the Rust type
//! (`std::mem::offset_of!`, `size_of`, `align_of`, the iceoryx2 type name), so the
//! document cannot drift from the code. When it fails it prints the correct heading and
//! table, ready to paste (the `meaning` column is the writer's to fill).

#![allow(clippy::unwrap_used)]

use std::mem::{align_of, offset_of, size_of, size_of_val};

use bytemuck::Zeroable;
use fitroom_shared_types::frame::{FloorPlane, JointSample};
use fitroom_shared_types::measurement::SphereMeasurement;
use fitroom_shared_types::parameters::{CapsuleParameters, SphereParameters};
use fitroom_shared_types::{
    CameraIntrinsics, FrameHeader, FrameMeasurement, SimulationParameters, SimulationParametersV2,
};
use iceoryx2::prelude::ZeroCopySend;

#[derive(Debug, PartialEq)]
struct Row {
    field: String,
    ty: String,
    offset: usize,
    size: usize,
}

#[derive(Debug, PartialEq)]
struct Layout {
    name: &'static str,
    type_name: String,
    size: usize,
    align: usize,
    rows: Vec<Row>,
}

/// `core::any::type_name` without module paths: `[fitroom_shared_types::x::Y; 15]`
/// becomes `[Y; 15]`.
fn short(type_name: &str) -> String {
    let mut out = String::new();
    let mut word = String::new();
    let mut chars = type_name.chars().peekable();
    while let Some(c) = chars.next() {
        if c.is_alphanumeric() || c == '_' {
            word.push(c);
        } else if c == ':' && chars.peek() == Some(&':') {
            chars.next();
            word.clear();
        } else {
            out.push_str(&word);
            word.clear();
            out.push(c);
        }
    }
    out.push_str(&word);
    out
}

macro_rules! layout {
    ($t:ty { $($f:ident),* $(,)? }) => {{
        let z: $t = Zeroable::zeroed();
        Layout {
            name: stringify!($t),
            // SAFETY: `type_name` only returns the type's name (the derive's string).
            type_name: unsafe { <$t as ZeroCopySend>::type_name() }.to_owned(),
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            rows: vec![$(Row {
                field: stringify!($f).to_owned(),
                ty: short(std::any::type_name_of_val(&z.$f)),
                offset: offset_of!($t, $f),
                size: size_of_val(&z.$f),
            }),*],
        }
    }};
}

/// Every type that lies in fitroom's shared memory, field by field in declaration order.
fn code_layouts() -> Vec<Layout> {
    vec![
        layout!(FrameHeader {
            frame_id,
            timestamp_us,
            capture_monotonic_ns,
            publish_monotonic_ns,
            intrinsics,
            depth_unit_mm,
            subject,
            joints,
            source_id,
            flags,
            floor,
        }),
        layout!(FloorPlane { point_mm, normal }),
        layout!(CameraIntrinsics {
            width,
            height,
            fx,
            fy,
            cx,
            cy
        }),
        layout!(JointSample {
            position_mm,
            confidence
        }),
        layout!(FrameMeasurement {
            frame_id,
            timestamp_us,
            capture_monotonic_ns,
            received_monotonic_ns,
            measured_monotonic_ns,
            subject,
            source_id,
            rejected,
            flags,
            subject_pixels,
            _pad,
            measures_mm,
            not_measured,
            _pad2,
            spheres,
            floor_source,
            floor,
            _pad3,
        }),
        layout!(SphereMeasurement {
            center_mm,
            radius_mm,
            no_sphere,
            bound,
            _pad
        }),
        layout!(SimulationParameters {
            session,
            first_timestamp_us,
            last_timestamp_us,
            last_capture_monotonic_ns,
            emitted_monotonic_ns,
            version,
            subject,
            source_id,
            frames_used,
            frames_rejected,
            window,
            body_mm,
            body_stddev_mm,
            spheres,
            avatar_scale,
            garment_scale,
            garment_id,
            capsules,
            garment_size,
            garment_cut,
            garment_size_margin,
            floor_point_mm,
            floor_normal,
            floor_source,
            _pad_floor,
        }),
        layout!(SimulationParametersV2 {
            layout1,
            body2_mm,
            body2_stddev_mm,
            garment_size_margin_mm,
            garment_size_dimension,
            z_scale,
            from_turn,
        }),
        layout!(SphereParameters {
            center_mm,
            radius_mm,
            radius_stddev_mm,
            frames_used,
        }),
        layout!(CapsuleParameters {
            start_mm,
            start_radius_mm,
            end_mm,
            end_radius_mm,
        }),
    ]
}

/// The table as the document should have it.
fn render(layout: &Layout) -> String {
    let mut text = format!(
        "#### `{}` — type name `{}`, {} bytes, alignment {}\n\n| field | type | offset | size | meaning |\n|---|---|---|---|---|\n",
        layout.name, layout.type_name, layout.size, layout.align
    );
    for row in &layout.rows {
        text.push_str(&format!(
            "| `{}` | `{}` | {} | {} | … |\n",
            row.field, row.ty, row.offset, row.size
        ));
    }
    text
}

fn strip(cell: &str) -> String {
    cell.trim().trim_matches('`').to_owned()
}

/// The number written just before `unit` in `heading` ("568 bytes").
fn number_before(heading: &str, unit: &str) -> Option<usize> {
    let end = heading.find(unit)?;
    heading[..end].split_whitespace().last()?.parse().ok()
}

fn number_after(heading: &str, word: &str) -> Option<usize> {
    let start = heading.find(word)? + word.len();
    heading[start..]
        .split(|c: char| !c.is_ascii_digit())
        .find(|s| !s.is_empty())?
        .parse()
        .ok()
}

/// The layout the document gives for `name`, or `None` when it has no such heading.
fn doc_layout(doc: &str, name: &'static str) -> Option<Layout> {
    let marker = format!("#### `{name}`");
    let mut lines = doc.lines().skip_while(|l| !l.starts_with(&marker));
    let heading = lines.next()?;
    let type_name = heading
        .split("type name `")
        .nth(1)
        .and_then(|s| s.split('`').next())
        .unwrap_or_default()
        .to_owned();
    let size = number_before(heading, " bytes").unwrap_or(0);
    let align = number_after(heading, "alignment").unwrap_or(0);
    let rows = lines
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2) // the column names and the separator
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').collect();
            Row {
                field: strip(cells.first().copied().unwrap_or_default()),
                ty: strip(cells.get(1).copied().unwrap_or_default()),
                offset: strip(cells.get(2).copied().unwrap_or_default())
                    .parse()
                    .unwrap_or(usize::MAX),
                size: strip(cells.get(3).copied().unwrap_or_default())
                    .parse()
                    .unwrap_or(usize::MAX),
            }
        })
        .collect();
    Some(Layout {
        name,
        type_name,
        size,
        align,
        rows,
    })
}

fn contracts_md() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/contracts.md");
    std::fs::read_to_string(path).unwrap()
}

#[test]
fn every_shared_memory_table_in_the_contracts_matches_the_rust_layout() {
    let doc = contracts_md();
    let mut wrong = Vec::new();
    for code in code_layouts() {
        if doc_layout(&doc, code.name).as_ref() != Some(&code) {
            wrong.push(render(&code));
        }
    }
    assert!(
        wrong.is_empty(),
        "docs/contracts.md disagrees with the code; the correct tables are:\n\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_tables_cover_every_byte_so_a_forgotten_field_cannot_hide() {
    // Fields follow each other without gaps (the types are `Pod`: padding is an explicit
    // field), and the last one ends at the type's size, so a field added to a struct
    // but not to `code_layouts` (and so not to the document) fails here.
    for layout in code_layouts() {
        let mut end = 0;
        for row in &layout.rows {
            assert_eq!(
                row.offset, end,
                "{}: a gap before {}",
                layout.name, row.field
            );
            end = row.offset + row.size;
        }
        assert_eq!(
            end, layout.size,
            "{}: bytes after the last field",
            layout.name
        );
    }
}

#[test]
fn the_wire_is_little_endian() {
    // The contracts say little-endian: fitroom runs on x86-64 and AArch64 Linux, and
    // writes its types in native order.
    const { assert!(cfg!(target_endian = "little")) };
    assert_eq!(1u32.to_ne_bytes(), [1, 0, 0, 0]);
}

#[test]
fn the_table_parser_reads_what_render_writes() {
    for code in code_layouts() {
        assert_eq!(doc_layout(&render(&code), code.name), Some(code));
    }
    assert_eq!(short("[fitroom_shared_types::a::B; 15]"), "[B; 15]");
    assert_eq!(short("u8"), "u8");
}
