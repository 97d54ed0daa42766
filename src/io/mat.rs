//! A reader for the numeric matrices of MATLAB Level 5 MAT-files (what `save -v7` writes).
//!
//! Written here rather than using the `matfile` crate (0.5): that crate reads the GRASS files,
//! but panics (integer overflow) on corrupt dimension or size fields, prints to stdout/stderr
//! from library code, misreads `int32` matrices, and reports errors without any position.
//! This reader is small because it only needs real numeric matrices: every element is
//! bounds-checked against the bytes actually present before anything is allocated, so a
//! corrupt size field gives an error naming the file and byte offset, never a panic or a huge
//! allocation.
//!
//! Supported: both byte orders, `miCOMPRESSED` (zlib) elements, the small data element format,
//! any numeric class (`double`, `single`, `int8`..`uint64`, logical) with any numeric storage
//! type, converted to `f64` (64-bit integers beyond 2^53 round). Cell, struct, object, char,
//! sparse and complex variables are listed in [`MatFile::skipped`] and otherwise ignored.

use crate::error::{read_file, Error, Result};
use flate2::read::ZlibDecoder;
use std::io::Read;
use std::path::{Path, PathBuf};

const HEADER_LEN: usize = 128;

// Data types of the MAT-file format.
const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;

/// Deflate cannot expand data by more than about 1032:1; a compressed element whose inner tag
/// claims more is corrupt and is refused before any inflating.
const MAX_DEFLATE_RATIO: usize = 1032;

/// Largest decompressed element accepted (the GRASS files inflate to under 8 MiB).
pub const MAX_DECOMPRESSED_BYTES: usize = 256 << 20;

/// Most values a matrix may hold (each becomes 8 bytes; GRASS's largest has 885 600).
pub const MAX_MATRIX_VALUES: usize = 32 << 20;

/// One real numeric matrix, converted to `f64`.
#[derive(Debug, Clone, PartialEq)]
pub struct MatMatrix {
    /// The MATLAB variable name.
    pub name: String,
    /// The MATLAB class it was saved as (`double`, `int16`...).
    pub class: &'static str,
    /// All dimensions (at least two).
    pub dims: Vec<usize>,
    /// First dimension.
    pub rows: usize,
    /// Product of the other dimensions.
    pub cols: usize,
    /// Column-major values: entry (r, c) is `data[c * rows + r]`.
    pub data: Vec<f64>,
}

impl MatMatrix {
    /// Entry (row, col), `None` outside the matrix.
    pub fn get(&self, row: usize, col: usize) -> Option<f64> {
        if row < self.rows && col < self.cols {
            self.data.get(col * self.rows + row).copied()
        } else {
            None
        }
    }

    /// Column `col` as a slice, `None` outside the matrix.
    pub fn column(&self, col: usize) -> Option<&[f64]> {
        if col < self.cols {
            self.data.get(col * self.rows..(col + 1) * self.rows)
        } else {
            None
        }
    }
}

/// A variable that is not a real numeric matrix, so it was not decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedVariable {
    /// The MATLAB variable name.
    pub name: String,
    /// What it is (`cell`, `struct`, `complex double`...).
    pub what: String,
}

/// The numeric matrices of a MAT-file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatFile {
    /// The file it was read from, as given (errors name it).
    pub path: PathBuf,
    /// The text at the start of the header ("MATLAB 5.0 MAT-file, Platform: ...").
    pub description: String,
    /// Whether the file is big-endian (its header's byte-order mark reads `MI`).
    pub big_endian: bool,
    /// The real numeric matrices, in file order.
    pub matrices: Vec<MatMatrix>,
    /// Variables that are not real numeric matrices, in file order.
    pub skipped: Vec<SkippedVariable>,
}

impl MatFile {
    /// Reads and decodes a file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::parse(&read_file(path)?, path)
    }

    /// Decodes the bytes of a file; `path` names it in errors.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self> {
        let (description, big_endian) = parse_header(bytes, path)?;
        let mut out = MatFile {
            path: path.to_path_buf(),
            description,
            big_endian,
            matrices: vec![],
            skipped: vec![],
        };
        let p = Parser {
            path,
            big: big_endian,
        };
        p.parse_elements(bytes, HEADER_LEN, Origin::File, &mut out)?;
        Ok(out)
    }

    /// The numeric matrix called `name`.
    pub fn find(&self, name: &str) -> Option<&MatMatrix> {
        self.matrices.iter().find(|m| m.name == name)
    }

    /// Like [`MatFile::find`], but an error that says what the file holds instead.
    pub fn require(&self, name: &str) -> Result<&MatMatrix> {
        if let Some(m) = self.find(name) {
            return Ok(m);
        }
        let message = if let Some(s) = self.skipped.iter().find(|s| s.name == name) {
            format!("variable `{name}` is a {}, not a real numeric matrix", s.what)
        } else {
            let names: Vec<&str> = self
                .matrices
                .iter()
                .map(|m| m.name.as_str())
                .chain(self.skipped.iter().map(|s| s.name.as_str()))
                .collect();
            format!("no variable `{name}` (the file holds {names:?})")
        };
        Err(Error::parse(&self.path, "variables", message))
    }

    /// Takes the numeric matrix called `name` out of the file's list.
    pub fn take(&mut self, name: &str) -> Result<MatMatrix> {
        self.require(name)?;
        let i = self
            .matrices
            .iter()
            .position(|m| m.name == name)
            .expect("require found it");
        Ok(self.matrices.swap_remove(i))
    }
}

/// Reads the numeric matrices of a MAT-file.
pub fn read_matrices(path: impl AsRef<Path>) -> Result<Vec<MatMatrix>> {
    Ok(MatFile::read(path)?.matrices)
}

/// Checks the 128-byte header; returns its text and whether the file is big-endian.
fn parse_header(bytes: &[u8], path: &Path) -> Result<(String, bool)> {
    if bytes.len() < HEADER_LEN {
        return Err(Error::parse(
            path,
            "byte 0",
            format!(
                "file has {} bytes, too short for the {HEADER_LEN}-byte MAT-file header",
                bytes.len()
            ),
        ));
    }
    let text = String::from_utf8_lossy(&bytes[..116])
        .trim_end_matches(['\0', ' '])
        .to_string();
    if bytes[..4].contains(&0) {
        return Err(Error::parse(
            path,
            "byte 0",
            "not a Level 5 MAT-file (a Level 4 file, or not a MAT-file at all)",
        ));
    }
    let big = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        other => {
            return Err(Error::parse(
                path,
                "byte 126",
                format!("endian indicator is {other:?}, not \"IM\" or \"MI\": not a MAT-file"),
            ))
        }
    };
    let v = [bytes[124], bytes[125]];
    let version = if big {
        u16::from_be_bytes(v)
    } else {
        u16::from_le_bytes(v)
    };
    if version != 0x0100 {
        let hint = if version == 0x0200 {
            " (a v7.3 HDF5 file; save it again with -v7)"
        } else {
            ""
        };
        return Err(Error::parse(
            path,
            "byte 124",
            format!("MAT-file version {version:#06x} is not supported{hint}"),
        ));
    }
    Ok((text, big))
}

/// Where a buffer comes from, so offsets in errors can be found again.
#[derive(Debug, Clone, Copy)]
enum Origin {
    File,
    /// The decompressed content of the `miCOMPRESSED` element whose tag is at this file offset.
    Compressed {
        at: usize,
    },
}

/// A data element tag: its type, and where its data starts and ends in the buffer.
#[derive(Debug, Clone, Copy)]
struct Tag {
    ty: u32,
    /// Offset of the tag.
    at: usize,
    start: usize,
    end: usize,
    /// Offset after the element and its padding (clamped to the buffer).
    next: usize,
}

impl Tag {
    fn len(&self) -> usize {
        self.end - self.start
    }
}

struct Parser<'p> {
    path: &'p Path,
    big: bool,
}

impl Parser<'_> {
    fn err(&self, origin: Origin, offset: usize, message: impl Into<String>) -> Error {
        let place = match origin {
            Origin::File => format!("byte {offset}"),
            Origin::Compressed { at } => {
                format!("byte {offset} of the data decompressed from the element at byte {at}")
            }
        };
        Error::parse(self.path, place, message)
    }

    fn u32_at(&self, buf: &[u8], at: usize) -> u32 {
        let b = [buf[at], buf[at + 1], buf[at + 2], buf[at + 3]];
        if self.big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    }

    /// Reads the tag at `at`, checking that its data lies inside `buf[..limit]`.
    fn tag(&self, buf: &[u8], at: usize, limit: usize, origin: Origin) -> Result<Tag> {
        if limit < at || limit - at < 8 {
            return Err(self.err(
                origin,
                at,
                format!(
                    "truncated: a data element tag needs 8 bytes, {} left",
                    limit.saturating_sub(at)
                ),
            ));
        }
        let first = self.u32_at(buf, at);
        if first >> 16 != 0 {
            // Small data element: type and size share the first 4 bytes, data the next 4.
            let (ty, len) = (first & 0xffff, (first >> 16) as usize);
            if len > 4 {
                return Err(self.err(
                    origin,
                    at,
                    format!("small data element claims {len} bytes (at most 4 fit)"),
                ));
            }
            return Ok(Tag {
                ty,
                at,
                start: at + 4,
                end: at + 4 + len,
                next: at + 8,
            });
        }
        let len = self.u32_at(buf, at + 4) as usize;
        let start = at + 8;
        if len > limit - start {
            return Err(self.err(
                origin,
                at,
                format!(
                    "truncated: element of type {first} claims {len} bytes, only {} left",
                    limit - start
                ),
            ));
        }
        let end = start + len;
        let padded = start + len.div_ceil(8) * 8;
        Ok(Tag {
            ty: first,
            at,
            start,
            end,
            next: padded.min(limit),
        })
    }

    /// Parses the top-level elements of `buf` from `pos` to its end.
    fn parse_elements(&self, buf: &[u8], mut pos: usize, origin: Origin, out: &mut MatFile) -> Result<()> {
        while pos < buf.len() {
            let tag = self.tag(buf, pos, buf.len(), origin)?;
            match tag.ty {
                MI_MATRIX => {
                    self.parse_matrix(buf, &tag, origin, out)?;
                    pos = tag.next;
                }
                MI_COMPRESSED if matches!(origin, Origin::File) => {
                    let inner = self.decompress(&buf[tag.start..tag.end], tag.at)?;
                    self.parse_elements(&inner, 0, Origin::Compressed { at: tag.at }, out)?;
                    // Compressed elements are not padded.
                    pos = tag.end;
                }
                ty => {
                    return Err(self.err(
                        origin,
                        tag.at,
                        format!("element of type {ty} where a matrix or compressed matrix was expected"),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Inflates a zlib stream, reading no more than its first tag says it holds.
    fn decompress(&self, data: &[u8], at: usize) -> Result<Vec<u8>> {
        let corrupt =
            |e: std::io::Error| self.err(Origin::File, at, format!("compressed element is corrupt: {e}"));
        let mut dec = ZlibDecoder::new(data);
        let mut head = [0u8; 8];
        dec.read_exact(&mut head).map_err(corrupt)?;
        let first = self.u32_at(&head, 0);
        let total = if first >> 16 != 0 {
            8
        } else {
            (self.u32_at(&head, 4) as usize).div_ceil(8) * 8 + 8
        };
        if total > MAX_DECOMPRESSED_BYTES {
            return Err(self.err(
                Origin::File,
                at,
                format!(
                    "compressed element claims {total} bytes, more than the {MAX_DECOMPRESSED_BYTES} this reader accepts"
                ),
            ));
        }
        let most = data.len().saturating_mul(MAX_DEFLATE_RATIO) + 64;
        if total > most {
            return Err(self.err(
                Origin::File,
                at,
                format!(
                    "compressed element claims {total} bytes, more than its {} compressed bytes can hold",
                    data.len()
                ),
            ));
        }
        // Reserve what typical data needs (GRASS boxes inflate 5x), not what a corrupt tag
        // claims: the buffer only grows as far as the stream really inflates.
        let mut out = Vec::with_capacity(total.min(data.len().saturating_mul(8) + 4096));
        out.extend_from_slice(&head);
        // One byte more than expected tells a stream that is too long from one that fits.
        dec.take((total - 8 + 1) as u64)
            .read_to_end(&mut out)
            .map_err(corrupt)?;
        if out.len() > total {
            return Err(self.err(
                Origin::File,
                at,
                format!("compressed element holds more than the {total} bytes its tag says"),
            ));
        }
        Ok(out)
    }

    /// Parses a `miMATRIX` element into `out`.
    fn parse_matrix(&self, buf: &[u8], m: &Tag, origin: Origin, out: &mut MatFile) -> Result<()> {
        let limit = m.end;
        // Array flags: class in the low byte, complex/global/logical bits above.
        let flags = self.tag(buf, m.start, limit, origin)?;
        if flags.ty != MI_UINT32 || flags.len() != 8 {
            return Err(self.err(
                origin,
                flags.at,
                format!(
                    "array flags must be 8 bytes of type uint32, found {} bytes of type {}",
                    flags.len(),
                    flags.ty
                ),
            ));
        }
        let word = self.u32_at(buf, flags.start);
        let class_code = word & 0xff;
        let complex = word & 0x0800 != 0;

        let dims_tag = self.tag(buf, flags.next, limit, origin)?;
        if dims_tag.ty != MI_INT32 || dims_tag.len() < 8 || dims_tag.len() % 4 != 0 {
            return Err(self.err(
                origin,
                dims_tag.at,
                format!(
                    "dimensions must be at least two int32 values, found {} bytes of type {}",
                    dims_tag.len(),
                    dims_tag.ty
                ),
            ));
        }
        let mut dims = Vec::with_capacity(dims_tag.len() / 4);
        for at in (dims_tag.start..dims_tag.end).step_by(4) {
            let d = self.u32_at(buf, at) as i32;
            if d < 0 {
                return Err(self.err(origin, at, format!("negative dimension {d}")));
            }
            dims.push(d as usize);
        }

        let name_tag = self.tag(buf, dims_tag.next, limit, origin)?;
        if !matches!(name_tag.ty, MI_INT8 | MI_UINT8 | MI_UTF8) {
            return Err(self.err(
                origin,
                name_tag.at,
                format!("array name must be text, found type {}", name_tag.ty),
            ));
        }
        let name = std::str::from_utf8(&buf[name_tag.start..name_tag.end])
            .map_err(|_| self.err(origin, name_tag.start, "array name is not valid text"))?
            .to_string();

        let Some(class) = numeric_class(class_code) else {
            let what = match class_code {
                1 => "cell".to_string(),
                2 => "struct".to_string(),
                3 => "object".to_string(),
                4 => "char array".to_string(),
                5 => "sparse matrix".to_string(),
                c => {
                    return Err(self.err(
                        origin,
                        flags.start,
                        format!("unknown array class {c} for `{name}`"),
                    ))
                }
            };
            out.skipped.push(SkippedVariable { name, what });
            return Ok(());
        };
        if complex {
            out.skipped.push(SkippedVariable {
                name,
                what: format!("complex {class} matrix"),
            });
            return Ok(());
        }

        let count = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        if count.is_none_or(|n| n > MAX_MATRIX_VALUES) {
            return Err(self.err(
                origin,
                dims_tag.start,
                format!("`{name}` is {dims:?}: more than the {MAX_MATRIX_VALUES} values this reader accepts"),
            ));
        }
        let real = self.tag(buf, name_tag.next, limit, origin)?;
        let size = element_size(real.ty).ok_or_else(|| {
            self.err(
                origin,
                real.at,
                format!("data of `{name}` has type {}, not a numeric type", real.ty),
            )
        })?;
        if real.len() % size != 0 || Some(real.len() / size) != count {
            return Err(self.err(
                origin,
                real.at,
                format!(
                    "`{name}` is {dims:?} but its data holds {} bytes of {size}-byte values",
                    real.len()
                ),
            ));
        }
        let data = self.convert(&buf[real.start..real.end], real.ty);
        let rows = dims[0];
        let cols = dims[1..].iter().product();
        out.matrices.push(MatMatrix {
            name,
            class,
            dims,
            rows,
            cols,
            data,
        });
        Ok(())
    }

    /// Converts raw values of a numeric type (known, and a whole number of values) to f64.
    fn convert(&self, raw: &[u8], ty: u32) -> Vec<f64> {
        macro_rules! conv {
            ($t:ty, $n:expr) => {
                raw.chunks_exact($n)
                    .map(|c| {
                        let b: [u8; $n] = c.try_into().expect("chunk size");
                        (if self.big {
                            <$t>::from_be_bytes(b)
                        } else {
                            <$t>::from_le_bytes(b)
                        }) as f64
                    })
                    .collect()
            };
        }
        match ty {
            MI_INT8 => raw.iter().map(|&b| b as i8 as f64).collect(),
            MI_UINT8 => raw.iter().map(|&b| b as f64).collect(),
            MI_INT16 => conv!(i16, 2),
            MI_UINT16 => conv!(u16, 2),
            MI_INT32 => conv!(i32, 4),
            MI_UINT32 => conv!(u32, 4),
            MI_SINGLE => conv!(f32, 4),
            MI_DOUBLE => conv!(f64, 8),
            MI_INT64 => conv!(i64, 8),
            MI_UINT64 => conv!(u64, 8),
            _ => unreachable!("element_size accepted only numeric types"),
        }
    }
}

fn element_size(ty: u32) -> Option<usize> {
    Some(match ty {
        MI_INT8 | MI_UINT8 => 1,
        MI_INT16 | MI_UINT16 => 2,
        MI_INT32 | MI_UINT32 | MI_SINGLE => 4,
        MI_DOUBLE | MI_INT64 | MI_UINT64 => 8,
        _ => return None,
    })
}

fn numeric_class(code: u32) -> Option<&'static str> {
    Some(match code {
        6 => "double",
        7 => "single",
        8 => "int8",
        9 => "uint8",
        10 => "int16",
        11 => "uint16",
        12 => "int32",
        13 => "uint32",
        14 => "int64",
        15 => "uint64",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use flate2::write::ZlibEncoder;
    use flate2::Compression;
    use proptest::prelude::*;
    use std::io::Write;

    /// Builds MAT-file bytes in either byte order (a writer for tests only).
    struct Writer {
        big: bool,
    }

    impl Writer {
        fn u32(&self, v: u32) -> [u8; 4] {
            if self.big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        }

        fn header(&self) -> Vec<u8> {
            let mut h = format!("{:<116}", "MATLAB 5.0 MAT-file, test").into_bytes();
            h.extend([0u8; 8]);
            if self.big {
                h.extend(0x0100u16.to_be_bytes());
                h.extend(b"MI");
            } else {
                h.extend(0x0100u16.to_le_bytes());
                h.extend(b"IM");
            }
            h
        }

        fn element(&self, ty: u32, data: &[u8], small_ok: bool) -> Vec<u8> {
            let mut e = vec![];
            if small_ok && data.len() <= 4 {
                e.extend(self.u32(((data.len() as u32) << 16) | ty));
                e.extend(data);
                e.resize(8, 0);
                return e;
            }
            e.extend(self.u32(ty));
            e.extend(self.u32(data.len() as u32));
            e.extend(data);
            e.resize(8 + data.len().div_ceil(8) * 8, 0);
            e
        }

        fn matrix(&self, name: &str, class: u32, dims: &[i32], ty: u32, raw: &[u8]) -> Vec<u8> {
            let mut body = self.element(MI_UINT32, &[self.u32(class), self.u32(0)].concat(), false);
            let d: Vec<u8> = dims.iter().flat_map(|&x| self.u32(x as u32)).collect();
            body.extend(self.element(MI_INT32, &d, false));
            body.extend(self.element(MI_INT8, name.as_bytes(), true));
            body.extend(self.element(ty, raw, true));
            self.element(MI_MATRIX, &body, false)
        }

        fn compressed(&self, element: &[u8]) -> Vec<u8> {
            let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
            z.write_all(element).unwrap();
            let c = z.finish().unwrap();
            let mut e = vec![];
            e.extend(self.u32(MI_COMPRESSED));
            e.extend(self.u32(c.len() as u32));
            e.extend(c);
            e
        }

        fn doubles(&self, v: &[f64]) -> Vec<u8> {
            v.iter()
                .flat_map(|x| {
                    if self.big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    }
                })
                .collect()
        }

        fn i16s(&self, v: &[i16]) -> Vec<u8> {
            v.iter()
                .flat_map(|x| {
                    if self.big {
                        x.to_be_bytes()
                    } else {
                        x.to_le_bytes()
                    }
                })
                .collect()
        }
    }

    fn sample(big: bool) -> Vec<u8> {
        let w = Writer { big };
        let mut f = w.header();
        // 2 x 3 double, column-major.
        f.extend(w.matrix(
            "a",
            6,
            &[2, 3],
            MI_DOUBLE,
            &w.doubles(&[1.0, 2.0, 3.0, 4.0, 5.5, -6.0]),
        ));
        // A double matrix stored as int16 (as MATLAB does for whole numbers), compressed.
        f.extend(w.compressed(&w.matrix("ops", 6, &[1, 4], MI_INT16, &w.i16s(&[0, 1, -1, 2]))));
        // Tiny int16 matrix whose data fits the small element format.
        f.extend(w.matrix("s", 10, &[1, 2], MI_INT16, &w.i16s(&[-7, 9])));
        // A char array, which is listed as skipped.
        f.extend(w.matrix("txt", 4, &[1, 2], 4, &[104, 0, 105, 0]));
        f
    }

    #[test]
    fn a_matrix_too_large_to_widen_is_refused_before_conversion() {
        // 40 M int8 zeros compress to about 40 KB; widened to f64 they would take 320 MB (the
        // issue's 1 MB file asked for 8 GB).
        let w = Writer { big: false };
        let n = MAX_MATRIX_VALUES + 8 * 1024 * 1024;
        let mut f = w.header();
        f.extend(w.compressed(&w.matrix("boxes", 6, &[1, n as i32], MI_INT8, &vec![0u8; n])));
        assert!(f.len() < 1 << 20, "{} bytes", f.len());
        let e = MatFile::parse(&f, Path::new("big.mat")).unwrap_err().to_string();
        assert!(
            e.contains("big.mat") && e.contains("values this reader accepts"),
            "{e}"
        );
    }

    #[test]
    fn reads_both_byte_orders_compressed_and_small_elements() {
        for big in [false, true] {
            let f = MatFile::parse(&sample(big), Path::new("t.mat")).unwrap();
            assert_eq!(f.big_endian, big);
            let a = f.require("a").unwrap();
            assert_eq!((a.rows, a.cols, a.class), (2, 3, "double"));
            assert_eq!(a.get(1, 2), Some(-6.0));
            assert_eq!(a.get(0, 1), Some(3.0));
            assert_eq!(a.column(2), Some(&[5.5, -6.0][..]));
            assert_eq!(a.get(2, 0), None);
            let ops = f.require("ops").unwrap();
            assert_eq!(ops.data, vec![0.0, 1.0, -1.0, 2.0]);
            assert_eq!(ops.dims, vec![1, 4]);
            let s = f.require("s").unwrap();
            assert_eq!((s.class, s.data.clone()), ("int16", vec![-7.0, 9.0]));
            assert_eq!(
                f.skipped,
                vec![SkippedVariable {
                    name: "txt".into(),
                    what: "char array".into()
                }]
            );
            let e = f.require("txt").unwrap_err().to_string();
            assert!(e.contains("char array"), "{e}");
            let e = f.require("nope").unwrap_err().to_string();
            assert!(e.contains("t.mat") && e.contains("\"ops\""), "{e}");
        }
    }

    #[test]
    fn errors_name_the_byte() {
        let w = Writer { big: false };
        let mut f = w.header();
        // Data holds 2 values for a 2 x 2 matrix.
        f.extend(w.matrix("a", 6, &[2, 2], MI_DOUBLE, &w.doubles(&[1.0, 2.0])));
        let e = MatFile::parse(&f, Path::new("x.mat")).unwrap_err().to_string();
        assert!(e.starts_with("x.mat: byte 176:"), "{e}");
        assert!(e.contains("[2, 2]"), "{e}");

        // Dimensions whose product overflows.
        let mut f = w.header();
        f.extend(w.matrix(
            "a",
            6,
            &[i32::MAX, i32::MAX, i32::MAX],
            MI_DOUBLE,
            &w.doubles(&[1.0]),
        ));
        assert!(MatFile::parse(&f, Path::new("x.mat")).is_err());

        // A tag claiming 4 GiB.
        let mut f = w.header();
        f.extend(w.u32(MI_MATRIX));
        f.extend(w.u32(u32::MAX));
        f.extend([0u8; 16]);
        let e = MatFile::parse(&f, Path::new("x.mat")).unwrap_err().to_string();
        assert!(e.contains("byte 128") && e.contains("truncated"), "{e}");

        // A compressed element whose inner tag claims far more than the stream can hold.
        let mut inner = w.u32(MI_MATRIX).to_vec();
        inner.extend(w.u32(u32::MAX - 16));
        let mut f = w.header();
        f.extend(w.compressed(&inner));
        let e = MatFile::parse(&f, Path::new("x.mat")).unwrap_err().to_string();
        assert!(e.contains("claims"), "{e}");

        let e = MatFile::parse(b"MATLAB", Path::new("x.mat"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("too short"), "{e}");
        let mut v73 = w.header();
        v73[124] = 0;
        v73[125] = 2;
        let e = MatFile::parse(&v73, Path::new("x.mat")).unwrap_err().to_string();
        assert!(e.contains("v7.3"), "{e}");
    }

    #[test]
    fn corrupt_compressed_stream_is_an_error() {
        let w = Writer { big: false };
        let mut f = w.header();
        f.extend(w.compressed(&w.matrix("a", 6, &[1, 3], MI_DOUBLE, &w.doubles(&[1.0, 2.0, 3.0]))));
        // The last 4 bytes are the zlib checksum of the decompressed data.
        let n = f.len();
        f[n - 2] ^= 0x40;
        let e = MatFile::parse(&f, Path::new("x.mat")).unwrap_err().to_string();
        assert!(e.contains("byte 128") && e.contains("corrupt"), "{e}");
    }

    fn real_file() -> Option<Vec<u8>> {
        crate::shared_data_for_test("grass-chairs/op_data.mat").map(|p| std::fs::read(p).unwrap())
    }

    #[test]
    fn reads_the_grass_op_file() {
        let Some(bytes) = real_file() else {
            return;
        };
        let f = MatFile::parse(&bytes, Path::new("op_data.mat")).unwrap();
        let ops = f.require("ops").unwrap();
        assert_eq!((ops.rows, ops.cols), (50, 2460));
        assert!(ops.data.iter().all(|&v| [-1.0, 0.0, 1.0, 2.0].contains(&v)));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn truncated_or_flipped_files_never_panic(
            cut in 0usize..4000,
            flips in proptest::collection::vec((0usize..4000, any::<u8>()), 0..6),
            big in any::<bool>(),
            real in any::<bool>(),
        ) {
            let mut bytes = match (real, real_file()) {
                (true, Some(b)) => b,
                _ => sample(big),
            };
            for (at, v) in flips {
                let n = bytes.len();
                bytes[at % n] ^= v;
            }
            bytes.truncate(cut.min(bytes.len()));
            let _ = MatFile::parse(&bytes, Path::new("fuzz.mat"));
        }

        /// Flips inside the decompressed matrix of the real file (re-compressed), so the
        /// structure parser, not just zlib, sees corrupt tags and sizes.
        #[test]
        fn corrupt_matrix_structure_never_panics(
            flips in proptest::collection::vec((0usize..80, any::<u8>()), 1..4),
            cut in 0usize..300,
        ) {
            let w = Writer { big: false };
            let mut inner = w.matrix("boxes", 6, &[3, 4], MI_INT16, &w.i16s(&[1; 12]));
            for (at, v) in flips {
                let n = inner.len();
                inner[at % n] ^= v;
            }
            inner.truncate(cut.min(inner.len()));
            let mut f = w.header();
            f.extend(w.compressed(&inner));
            let _ = MatFile::parse(&f, Path::new("fuzz.mat"));
            let mut g = w.header();
            g.extend(&inner);
            let _ = MatFile::parse(&g, Path::new("fuzz.mat"));
        }
    }
}
