//! The layout table of the message contract, written once.
//!
//! Every payload struct of [`crate::wire::msg`] is declared through [`payload!`], which defines the
//! `#[repr(C)]` struct *and* its [`Layout`] (the [`Payload::LAYOUT`] constant) from the same
//! declaration: field names and types, offsets (`offset_of!`), sizes, the iceoryx2 type name, and
//! the documentation (the doc comments), units, frames and clocks of the contract. From that one
//! table come the compile-time size/offset guards, the ROS 1 schemas of the recordings
//! ([`crate::wire::schema`]) and every generated contract output ([`crate::wire::contract`]: the C header, the
//! Python module, the Markdown tables).

use core::mem::size_of;

/// A primitive field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    U32,
    U64,
    F64,
}

impl Scalar {
    /// The C type.
    pub fn c(self) -> &'static str {
        match self {
            Scalar::U32 => "uint32_t",
            Scalar::U64 => "uint64_t",
            Scalar::F64 => "double",
        }
    }
    /// The Python ctypes type.
    pub fn py(self) -> &'static str {
        match self {
            Scalar::U32 => "ctypes.c_uint32",
            Scalar::U64 => "ctypes.c_uint64",
            Scalar::F64 => "ctypes.c_double",
        }
    }
    /// The Rust type.
    pub fn rust(self) -> &'static str {
        match self {
            Scalar::U32 => "u32",
            Scalar::U64 => "u64",
            Scalar::F64 => "f64",
        }
    }
    /// Size in bytes.
    pub const fn size(self) -> usize {
        match self {
            Scalar::U32 => 4,
            Scalar::U64 | Scalar::F64 => 8,
        }
    }
}

/// A field's type: a scalar, another payload struct, or a fixed array of either.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    Scalar(Scalar),
    /// `[scalar; n]`.
    ScalarArray(Scalar, usize),
    /// A struct of this contract.
    Struct(&'static Layout),
    /// `[struct; n]` with the name of the length constant.
    StructArray(&'static Layout, usize, &'static str),
}

impl FieldType {
    /// As written in the document (`f64[2]`, `RobotTruth[MAX_ROBOTS = 1024]`).
    pub fn doc(&self) -> String {
        match *self {
            FieldType::Scalar(s) => s.rust().into(),
            FieldType::ScalarArray(s, n) => format!("{}[{n}]", s.rust()),
            FieldType::Struct(l) => l.name.into(),
            FieldType::StructArray(l, n, c) => format!("{}[{c} = {n}]", l.name),
        }
    }

    /// The nested payload, if the field is a struct or an array of structs.
    pub fn nested(&self) -> Option<&'static Layout> {
        match *self {
            FieldType::Struct(l) | FieldType::StructArray(l, _, _) => Some(l),
            _ => None,
        }
    }
}

/// The contract's "not applicable" (unit, frame or clock of a field without one).
pub const NONE: &str = "—";

/// One field of a payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub ty: FieldType,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// SI unit, or [`NONE`].
    pub unit: &'static str,
    /// Reference frame of vectors, or [`NONE`].
    pub frame: &'static str,
    /// Clock of times, or [`NONE`].
    pub clock: &'static str,
    /// What it means (the field's doc comment).
    pub doc: &'static str,
    /// Recorded (ROS 1 schema) as a variable-length list of the payload's `count` valid entries,
    /// whose `u32` length takes the place of the 4 bytes before the array.
    pub ros_list: bool,
}

impl Field {
    /// The defaults the declarations override: no unit, frame or clock; a fixed array.
    pub const BLANK: Field = Field {
        name: "",
        ty: FieldType::Scalar(Scalar::U32),
        offset: 0,
        size: 0,
        unit: NONE,
        frame: NONE,
        clock: NONE,
        doc: "",
        ros_list: false,
    };

    /// Unit, frame and clock as a note (`m; world frame; CLOCK_MONOTONIC clock`), then the doc.
    pub fn notes(&self) -> String {
        let mut notes = vec![];
        if self.unit != NONE {
            notes.push(self.unit.to_string());
        }
        if self.frame != NONE {
            notes.push(format!("{} frame", self.frame));
        }
        if self.clock != NONE {
            notes.push(format!("{} clock", self.clock));
        }
        notes.push(self.doc.to_string());
        notes.join("; ")
    }
}

/// One payload struct.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Rust name (`Truth`); the C name is `Swarm` + this, the Python class this.
    pub name: &'static str,
    /// iceoryx2 type name (`swarm::Truth`).
    pub type_name: &'static str,
    /// ROS 1 type name of its recorded schema (`swarm/Truth`).
    pub ros_name: &'static str,
    pub size: usize,
    pub align: usize,
    /// What it is (the struct's doc comment).
    pub doc: &'static str,
    pub fields: &'static [Field],
}

impl Layout {
    /// Name of the C struct.
    pub fn c_name(&self) -> String {
        format!("Swarm{}", self.name)
    }

    /// The field named `name`.
    pub fn field(&self, name: &str) -> Option<&'static Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// A payload of the message contract: a `#[repr(C)]` struct of `u32`/`u64`/`f64` (arrays and
/// nested payloads of them) with explicit padding fields, declared with [`payload!`].
///
/// # Safety
/// Implemented only by [`payload!`]. Every bit pattern must be a valid value and the struct must
/// have no implicit padding (the fields tile it, checked at compile time by the macro), so that a
/// payload may be read as bytes and written from bytes.
pub unsafe trait Payload: Copy + 'static {
    /// The payload's row of the layout table.
    const LAYOUT: &'static Layout;
}

/// A doc comment's text as one line: the `///` lines joined, leading and trailing blanks removed.
pub const fn doc_text(s: &'static str) -> &'static str {
    let mut b = s.as_bytes();
    while let [b' ' | b'\n', rest @ ..] = b {
        b = rest;
    }
    while let [rest @ .., b' ' | b'\n'] = b {
        b = rest;
    }
    match core::str::from_utf8(b) {
        Ok(s) => s,
        Err(_) => panic!("doc comment is not UTF-8"),
    }
}

/// Checks at compile time that the fields tile the struct from 0 to its size, in order, without
/// a gap or overlap: no implicit padding, so the bytes are the ROS 1 serialization and C, Python
/// and Rust agree.
pub const fn check_tiling(l: &Layout) {
    let mut at = 0;
    let mut k = 0;
    while k < l.fields.len() {
        let f = &l.fields[k];
        if f.offset != at {
            panic!("a payload field does not start where the previous one ends (implicit padding)");
        }
        at += f.size;
        k += 1;
    }
    if at != l.size {
        panic!("the fields of a payload do not cover its size (trailing padding)");
    }
}

/// The [`FieldType`] of a field from its Rust type tokens.
macro_rules! field_type {
    (u32) => {
        $crate::wire::layout::FieldType::Scalar($crate::wire::layout::Scalar::U32)
    };
    (u64) => {
        $crate::wire::layout::FieldType::Scalar($crate::wire::layout::Scalar::U64)
    };
    (f64) => {
        $crate::wire::layout::FieldType::Scalar($crate::wire::layout::Scalar::F64)
    };
    ([f64; $n:tt]) => {
        $crate::wire::layout::FieldType::ScalarArray($crate::wire::layout::Scalar::F64, $n)
    };
    ([$t:ident; $n:ident]) => {
        $crate::wire::layout::FieldType::StructArray(<$t as $crate::wire::layout::Payload>::LAYOUT, $n, stringify!($n))
    };
    ($t:ident) => {
        $crate::wire::layout::FieldType::Struct(<$t as $crate::wire::layout::Payload>::LAYOUT)
    };
}
pub(crate) use field_type;

/// Declares one payload struct and its row of the layout table together.
///
/// ```text
/// payload! {
///     /// What it is (the contract's description).
///     #[derive(Debug, Clone, Copy, Default, PartialEq)]
///     #[wire(type_name = "swarm::Odometry")]
///     pub struct Odometry {
///         /// What the field means (the contract's description).
///         #[wire(unit = "m", frame = "world")]
///         pub p_hat: [f64; 2],
///         …
///     }
/// }
/// ```
///
/// Field types are `u32`, `u64`, `f64`, `[f64; N]`, another payload, or `[Payload; CONST]`.
/// `#[wire(…)]` of a field sets [`Field`] members (`unit`, `frame`, `clock`, `ros_list`). With
/// the `ipc` feature the struct also derives iceoryx2's `ZeroCopySend` with the type name (the
/// invoking module imports `iceoryx2::prelude::ZeroCopySend`).
macro_rules! payload {
    (
        $(#[doc = $doc:tt])*
        #[derive($($derive:path),* $(,)?)]
        #[wire(type_name = $tn:tt)]
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:tt])*
                $(#[wire($($k:ident = $v:tt),* $(,)?)])?
                pub $f:ident : $fty:tt,
            )*
        }
    ) => {
        $(#[doc = $doc])*
        #[derive($($derive),*)]
        #[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
        #[cfg_attr(feature = "ipc", type_name($tn))]
        #[repr(C)]
        pub struct $name {
            $(
                $(#[doc = $fdoc])*
                $(
                    #[doc = ""]
                    #[doc = concat!("Contract: ", $(stringify!($k), " = ", stringify!($v), "; ",)*)]
                )?
                pub $f: $fty,
            )*
        }

        // SAFETY: a repr(C) struct of u32/u64/f64 (arrays and payloads of them), every bit
        // pattern valid; `check_tiling` below proves there is no implicit padding.
        unsafe impl $crate::wire::layout::Payload for $name {
            const LAYOUT: &'static $crate::wire::layout::Layout = &$crate::wire::layout::Layout {
                name: stringify!($name),
                type_name: $tn,
                ros_name: concat!("swarm/", stringify!($name)),
                size: ::core::mem::size_of::<$name>(),
                align: ::core::mem::align_of::<$name>(),
                doc: $crate::wire::layout::doc_text(concat!($($doc),*)),
                fields: &[$(
                    $crate::wire::layout::Field {
                        name: stringify!($f),
                        ty: $crate::wire::layout::field_type!($fty),
                        offset: ::core::mem::offset_of!($name, $f),
                        size: ::core::mem::size_of::<$fty>(),
                        doc: $crate::wire::layout::doc_text(concat!($($fdoc),*)),
                        $($($k: $v,)*)?
                        ..$crate::wire::layout::Field::BLANK
                    }
                ),*],
            };
        }

        const _: () = $crate::wire::layout::check_tiling(<$name as $crate::wire::layout::Payload>::LAYOUT);
    };
}
pub(crate) use payload;

/// Size of a payload's serialization when it has no variable-length list.
pub fn fixed_wire_size(l: &Layout) -> Option<usize> {
    l.fields.iter().try_fold(0, |acc, f| {
        if f.ros_list {
            return None;
        }
        Some(
            acc + match f.ty {
                FieldType::Scalar(s) => s.size(),
                FieldType::ScalarArray(s, n) => n * s.size(),
                FieldType::Struct(d) => fixed_wire_size(d)?,
                FieldType::StructArray(d, n, _) => n * fixed_wire_size(d)?,
            },
        )
    })
}

/// The bytes of a payload as it lies in memory.
pub fn as_bytes<T: Payload>(v: &T) -> &[u8] {
    // SAFETY: T is a repr(C) payload of u32/u64/f64 fields whose explicit padding fields leave no
    // uninitialised byte (`check_tiling`); reading it as bytes is sound.
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A payload from its bytes (`None` if the length is not `size_of::<T>()`).
pub fn from_bytes<T: Payload + Default>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != size_of::<T>() {
        return None;
    }
    let mut v = T::default();
    // SAFETY: every bit pattern is a valid value of these plain-old-data payloads (integers and
    // floats only), and the lengths are equal.
    unsafe { core::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut v as *mut T).cast::<u8>(), bytes.len()) };
    Some(v)
}
