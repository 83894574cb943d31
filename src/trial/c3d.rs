//! C3D files: header, parameter section and data section (Intel, DEC and MIPS
//! processors; integer and floating-point storage), force platforms of TYPE 1–4
//! following the C3D specification, and events.
//!
//! gaitlab reads C3D itself rather than through c3dio 0.8: that crate drops the TYPE-4
//! CAL_MATRIX, returns zero event times, and removes parameters from its table while
//! parsing, so the FORCE_PLATFORM and EVENT groups could not be re-read (checked on the
//! shared trials; see ARCHITECTURE.md).

use super::points::{SortedPoints, sort_points};
use super::{Event, EventKind, EventSource, ForcePlate, LengthUnit, Side};
use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3, nan3};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// Byte order / float format of the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    Intel,
    Dec,
    Mips,
}

/// The value of one parameter.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamData {
    Char(Vec<u8>),
    Byte(Vec<u8>),
    Int(Vec<i16>),
    Float(Vec<f32>),
}

/// A C3D parameter: dimensions (first fastest, as in the file) and data.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub dims: Vec<usize>,
    pub data: ParamData,
}

impl Param {
    /// A character array of `v`, each padded with spaces to the longest.
    pub fn strings_of(v: &[String]) -> Param {
        let len = v.iter().map(|s| s.len()).max().unwrap_or(1).max(1);
        let mut d = Vec::new();
        for s in v {
            let mut b = s.as_bytes().to_vec();
            b.resize(len, b' ');
            d.extend(b);
        }
        Param {
            dims: vec![len, v.len()],
            data: ParamData::Char(d),
        }
    }
    /// Numeric values as f64 (chars give an empty list).
    pub fn numbers(&self) -> Vec<f64> {
        match &self.data {
            ParamData::Char(_) => vec![],
            ParamData::Byte(b) => b.iter().map(|&x| x as f64).collect(),
            ParamData::Int(v) => v.iter().map(|&x| x as f64).collect(),
            ParamData::Float(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }
    /// Strings of a character parameter: dims[0] is the string length.
    pub fn strings(&self) -> Vec<String> {
        match &self.data {
            ParamData::Char(c) => {
                if self.dims.is_empty() {
                    return vec![text_of(c).trim().to_string()];
                }
                let len = self.dims[0].max(1);
                c.chunks(len)
                    .map(|ch| {
                        text_of(ch)
                            .trim_matches(|x: char| x == '\0' || x.is_whitespace())
                            .to_string()
                    })
                    .collect()
            }
            _ => vec![],
        }
    }
    /// First numeric value.
    pub fn scalar(&self) -> Option<f64> {
        self.numbers().first().copied()
    }
}

/// Characters of a C3D string: UTF-8 when they are, else Latin-1 (older writers store 'µV'
/// and '°' as single bytes), control characters other than NUL as spaces.
fn text_of(bytes: &[u8]) -> String {
    let s = match std::str::from_utf8(bytes) {
        Ok(s) => s.to_string(),
        Err(_) => bytes.iter().map(|&b| b as char).collect(),
    };
    s.chars()
        .map(|c| if c.is_control() && c != '\0' { ' ' } else { c })
        .collect()
}

/// A parsed C3D file (raw content; see [`read`] for the interpreted trial).
#[derive(Debug, Clone)]
pub struct C3dFile {
    pub path: PathBuf,
    pub processor: Processor,
    pub n_points: usize,
    pub first_frame: u32,
    pub frames: usize,
    pub point_scale: f32,
    pub frame_rate: f64,
    /// Analog samples per channel per point frame.
    pub analog_per_frame: usize,
    /// Parameters by group and name (upper case).
    pub params: BTreeMap<String, BTreeMap<String, Param>>,
    /// Points: [point][frame] = (x, y, z, residual); residual < 0 means invalid.
    pub points: Vec<Vec<[f32; 4]>>,
    /// Analog: [channel][sample], raw values (before offset and scale).
    pub analog_raw: Vec<Vec<f32>>,
    /// Header events (time, label) when the file has no EVENT group.
    pub header_events: Vec<(f32, String)>,
    /// What the reader tolerated (a short ANALOG:SCALE, a cut last frame, a header the
    /// parameters contradict …): each becomes a warning of the trial.
    pub notes: Vec<String>,
}

struct Reader<'a> {
    buf: &'a [u8],
    proc_: Processor,
    path: &'a Path,
}

impl Reader<'_> {
    fn bytes<const N: usize>(&self, pos: usize, what: &str) -> Result<[u8; N]> {
        self.buf
            .get(pos..pos + N)
            .and_then(|s| s.try_into().ok())
            .ok_or_else(|| {
                Error::format(
                    self.path,
                    what.to_string(),
                    format!("file ends at byte {} (needs byte {})", self.buf.len(), pos + N),
                )
            })
    }
    fn u8(&self, pos: usize, what: &str) -> Result<u8> {
        Ok(self.bytes::<1>(pos, what)?[0])
    }
    fn i8(&self, pos: usize, what: &str) -> Result<i8> {
        Ok(self.u8(pos, what)? as i8)
    }
    fn i16(&self, pos: usize, what: &str) -> Result<i16> {
        let b = self.bytes::<2>(pos, what)?;
        Ok(match self.proc_ {
            Processor::Mips => i16::from_be_bytes(b),
            _ => i16::from_le_bytes(b),
        })
    }
    fn u16(&self, pos: usize, what: &str) -> Result<u16> {
        Ok(self.i16(pos, what)? as u16)
    }
    fn f32(&self, pos: usize, what: &str) -> Result<f32> {
        let b = self.bytes::<4>(pos, what)?;
        Ok(decode_f32(self.proc_, b))
    }
}

fn decode_f32(p: Processor, b: [u8; 4]) -> f32 {
    match p {
        Processor::Intel => f32::from_le_bytes(b),
        Processor::Mips => f32::from_be_bytes(b),
        Processor::Dec => {
            // VAX F-float: word-swapped, exponent bias 2 higher than IEEE.
            let v = f32::from_le_bytes([b[2], b[3], b[0], b[1]]);
            if v == 0.0 { 0.0 } else { v / 4.0 }
        }
    }
}

/// Parse a C3D file from disk.
pub fn read_file(path: &Path) -> Result<C3dFile> {
    let buf = crate::io::read_limited(path, crate::io::MAX_DATA_BYTES)?;
    parse(path, &buf)
}

/// What a capture names, from its header and parameter section alone (its data not read):
/// cheap enough to look at every capture of a folder.
#[derive(Debug, Clone)]
pub struct C3dSummary {
    /// Point labels, the analysed subject's prefix stripped (other subjects' left out).
    pub labels: Vec<String>,
    /// The subjects the file names (the chosen one alone when one was chosen).
    pub subjects: Vec<String>,
    pub frames: usize,
    pub rate_hz: f64,
}

/// Read the header and parameter section of a C3D (see [`C3dSummary`]); `subject` as for
/// [`read_with`].
pub fn read_summary(path: &Path, subject: Option<&str>) -> Result<C3dSummary> {
    use std::io::Read as _;
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    // Opening a FIFO blocks: special files are refused before.
    if !meta.is_file() {
        return Err(Error::format(
            path,
            "",
            "not a regular file (a folder, FIFO or device): not read",
        ));
    }
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let len = meta.len().min(crate::io::MAX_TEXT_BYTES) as usize;
    let mut buf = Vec::new();
    let mut read_to = |buf: &mut Vec<u8>, n: usize| -> Result<()> {
        let n = n.min(len);
        if n > buf.len() {
            let mut rest = vec![0u8; n - buf.len()];
            file.read_exact(&mut rest).map_err(|e| Error::io(path, e))?;
            buf.extend(rest);
        }
        Ok(())
    };
    read_to(&mut buf, 512)?;
    let param_block = buf.first().copied().unwrap_or(0).max(2) as usize;
    read_to(&mut buf, param_block * 512)?;
    // The parameters lie between the parameter block (header byte 1) and the first data
    // block (header word 9, in the processor's byte order): read that far.
    let (processor, _) = processor_of(path, &buf)?;
    let data_block = Reader {
        buf: &buf,
        proc_: processor,
        path,
    }
    .u16(16, "header word 9")? as usize;
    let end_block = if data_block > param_block {
        data_block
    } else {
        param_block + 256
    };
    read_to(&mut buf, (end_block - 1) * 512)?;
    let (processor, pstart) = processor_of(path, &buf)?;
    let r = Reader {
        buf: &buf,
        proc_: processor,
        path,
    };
    let h = Header::read(&r)?;
    let (params, notes) = parse_params(&r, pstart, h.data_block)?;
    let get = |g: &str, n: &str| params.get(g).and_then(|m| m.get(n));
    let frames = frame_count(
        &h,
        get("POINT", "FRAMES"),
        get("TRIAL", "ACTUAL_START_FIELD"),
        get("TRIAL", "ACTUAL_END_FIELD"),
    );
    let f = C3dFile {
        path: path.to_path_buf(),
        processor,
        n_points: h.n_points,
        first_frame: h.first.max(1),
        frames,
        point_scale: h.scale,
        frame_rate: h.frame_rate,
        analog_per_frame: h.analog_per_frame,
        params,
        points: Vec::new(),
        analog_raw: Vec::new(),
        header_events: Vec::new(),
        notes,
    };
    let raw = f.point_labels();
    let (labels, keep, subjects) = unprefixed(&f, &raw, subject)?;
    Ok(C3dSummary {
        labels: labels
            .into_iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .map(|(l, _)| l)
            .collect(),
        subjects,
        frames,
        rate_hz: h.frame_rate,
    })
}

/// Parse C3D bytes (`path` for messages only).
pub fn parse(path: &Path, buf: &[u8]) -> Result<C3dFile> {
    let (processor, pstart) = processor_of(path, buf)?;
    let r = Reader {
        buf,
        proc_: processor,
        path,
    };
    let h = Header::read(&r)?;
    let (params, mut notes) = parse_params(&r, pstart, h.data_block)?;
    let header_events = parse_header_events(&r)?;
    let get = |g: &str, n: &str| params.get(g).and_then(|m| m.get(n));
    let frames = frame_count(
        &h,
        get("POINT", "FRAMES"),
        get("TRIAL", "ACTUAL_START_FIELD"),
        get("TRIAL", "ACTUAL_END_FIELD"),
    );
    if frames == 0 {
        return Err(Error::format(
            path,
            "header words 4-5",
            format!("first frame {}, last frame {}: no frames", h.first, h.last),
        ));
    }
    let rate_of = |g: &str| {
        get(g, "RATE")
            .and_then(Param::scalar)
            .filter(|r| *r > 0.0 && r.is_finite())
    };
    let analog_ratio = match (rate_of("ANALOG"), rate_of("POINT").or(Some(h.frame_rate))) {
        (Some(a), Some(p)) if (a / p - (a / p).round()).abs() < 1e-3 && a / p < 65536.0 => {
            Some((a / p).round() as usize)
        }
        _ => None,
    };
    let used = |g: &str| {
        get(g, "USED")
            .and_then(Param::scalar)
            .filter(|u| *u >= 0.0 && *u < 65536.0)
            .map(|u| u as usize)
    };
    let declared = Declared {
        points_used: get("POINT", "USED").and_then(|p| match &p.data {
            ParamData::Int(v) => v.first().map(|&x| x as u16 as usize),
            _ => used("POINT"),
        }),
        point_frames: get("POINT", "FRAMES").and_then(|p| match &p.data {
            ParamData::Int(v) => v.first().map(|&x| x as u16 as usize),
            _ => p.scalar().filter(|x| *x >= 0.0 && x.is_finite()).map(|x| x as usize),
        }),
        analog_used: get("ANALOG", "USED")
            .and_then(Param::scalar)
            .filter(|u| *u >= 0.0 && *u < 65536.0)
            .map(|u| u as usize),
        analog_ratio,
        header_frames: if h.last >= h.first {
            (h.last - h.first + 1) as usize
        } else {
            0
        },
        frames,
    };
    let layout = Layout::check(path, &h, &declared, buf.len(), &mut notes)?;
    let frames = layout.frames;
    let n_points = layout.n_points;
    let unsigned_analog = get("ANALOG", "FORMAT")
        .map(|p| {
            p.strings()
                .first()
                .map(|s| s.eq_ignore_ascii_case("UNSIGNED"))
                .unwrap_or(false)
        })
        .unwrap_or(false);
    let (points, analog_raw) = read_data(buf, processor, &h, &layout, frames, unsigned_analog);
    let mut f = C3dFile {
        path: path.to_path_buf(),
        processor,
        n_points,
        first_frame: h.first.max(1),
        frames,
        point_scale: h.scale,
        frame_rate: h.frame_rate,
        analog_per_frame: layout.analog_per_frame,
        params,
        points,
        analog_raw,
        header_events,
        notes: Vec::new(),
    };
    notes.extend(f.analog_parameter_notes());
    if let Some(n) = f.point_units_note() {
        notes.push(n);
    }
    f.notes = notes;
    Ok(f)
}

/// The processor type (parameter section byte 4) and where the parameter section starts.
fn processor_of(path: &Path, buf: &[u8]) -> Result<(Processor, usize)> {
    if buf.len() < 512 {
        return Err(Error::format(
            path,
            "header",
            format!("{} bytes: a C3D file starts with a 512-byte header", buf.len()),
        ));
    }
    if buf[1] != 0x50 {
        return Err(Error::format(
            path,
            "header byte 2",
            format!("expected the C3D key 0x50, found 0x{:02x}: not a C3D file", buf[1]),
        ));
    }
    let param_block = buf[0] as usize;
    if param_block < 2 {
        return Err(Error::format(
            path,
            "header byte 1",
            format!("parameter section pointer {param_block} (must be ≥ 2)"),
        ));
    }
    let pstart = (param_block - 1) * 512;
    let proc_byte = *buf.get(pstart + 3).ok_or_else(|| {
        Error::format(
            path,
            "header byte 1",
            format!("parameter block {param_block} lies beyond the end of the file"),
        )
    })?;
    let processor = match proc_byte {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Mips,
        x => {
            return Err(Error::format(
                path,
                "parameter section byte 4",
                format!("processor type {x} (expected 84 Intel, 85 DEC or 86 MIPS)"),
            ));
        }
    };
    Ok((processor, pstart))
}

/// The 512-byte header's words.
struct Header {
    n_points: usize,
    analog_total: usize,
    first: u32,
    last: u32,
    scale: f32,
    data_block: usize,
    analog_per_frame: usize,
    frame_rate: f64,
}

impl Header {
    fn read(r: &Reader) -> Result<Header> {
        let h = Header {
            n_points: r.u16(2, "header word 2")? as usize,
            analog_total: r.u16(4, "header word 3")? as usize,
            first: r.u16(6, "header word 4")? as u32,
            last: r.u16(8, "header word 5")? as u32,
            scale: r.f32(12, "header words 7-8")?,
            data_block: r.u16(16, "header word 9")? as usize,
            analog_per_frame: r.u16(18, "header word 10")? as usize,
            frame_rate: r.f32(20, "header words 11-12")? as f64,
        };
        if !(h.frame_rate > 0.0 && h.frame_rate.is_finite()) {
            return Err(Error::format(
                r.path,
                "header words 11-12",
                format!("frame rate {} (must be > 0)", h.frame_rate),
            ));
        }
        if !h.scale.is_finite() || h.scale == 0.0 {
            return Err(Error::format(
                r.path,
                "header words 7-8",
                format!("point scale factor {} (must be non-zero)", h.scale),
            ));
        }
        Ok(h)
    }
}

/// Frame count: the header's, or POINT:FRAMES / TRIAL:ACTUAL_*_FIELD for long files.
fn frame_count(h: &Header, point_frames: Option<&Param>, start: Option<&Param>, end: Option<&Param>) -> usize {
    let mut frames = if h.last >= h.first {
        (h.last - h.first + 1) as usize
    } else {
        0
    };
    if let Some(p) = point_frames {
        let v = match &p.data {
            ParamData::Int(v) => v.first().map(|&x| x as u16 as usize),
            _ => p.scalar().map(|x| x as usize),
        };
        if let Some(v) = v
            && v > frames
        {
            frames = v;
        }
    }
    if let (Some(s), Some(e)) = (start, end) {
        let field = |p: &Param| -> Option<usize> {
            let v = p.numbers();
            (v.len() == 2).then(|| (v[0] as i16 as u16) as usize + 65536 * ((v[1] as i16 as u16) as usize))
        };
        if let (Some(s), Some(e)) = (field(s), field(e))
            && e >= s
            && e - s + 1 > frames
        {
            frames = e - s + 1;
        }
    }
    frames
}

/// Where the data section is and how a frame is laid out, checked against the file's size.
struct Layout {
    is_float: bool,
    word: usize,
    n_points: usize,
    analog_channels: usize,
    /// Analog samples per channel per point frame.
    analog_per_frame: usize,
    bytes_per_frame: usize,
    dstart: usize,
    /// Frames read: the declared count, or fewer when the file holds fewer (see `check`).
    frames: usize,
}

/// What the parameters say of the layout, for the header's fallbacks.
struct Declared {
    /// POINT:USED.
    points_used: Option<usize>,
    /// ANALOG:USED.
    analog_used: Option<usize>,
    /// ANALOG:RATE / POINT:RATE when it is a whole number.
    analog_ratio: Option<usize>,
    /// The header's frame count (words 4–5).
    header_frames: usize,
    /// POINT:FRAMES (unsigned), when present.
    point_frames: Option<usize>,
    /// The largest count the header, POINT:FRAMES and TRIAL give.
    frames: usize,
}

impl Layout {
    /// The layout the header gives, or — where the header and the parameters disagree, or
    /// the file is cut — the one of the C3D manual's fallbacks that the file's size holds,
    /// each said in `notes`:
    /// - points: POINT:USED (the manual's authority), else the header's word 2;
    /// - analog channels: the header's samples per frame over samples per channel; else
    ///   ANALOG:USED channels at the header's samples per channel; else ANALOG:USED at
    ///   ANALOG:RATE / POINT:RATE samples per channel (some writers store the channel count
    ///   in header word 3);
    /// - frames: the largest of the counts declared (header, POINT:FRAMES, TRIAL) that the
    ///   data section holds; else, when only the last frames are cut short (at most 1 % of
    ///   them, or one), the complete ones. A file cut more than that is refused.
    fn check(path: &Path, h: &Header, d: &Declared, file_len: usize, notes: &mut Vec<String>) -> Result<Layout> {
        let is_float = h.scale < 0.0;
        let word = if is_float { 4 } else { 2 };
        if h.data_block < 2 {
            return Err(Error::format(
                path,
                "header word 9",
                format!("data section pointer {} (must be ≥ 2)", h.data_block),
            ));
        }
        let dstart = (h.data_block - 1) * 512;
        let available = file_len.saturating_sub(dstart);
        let mut frame_counts: Vec<usize> = [Some(d.header_frames), d.point_frames, Some(d.frames)]
            .into_iter()
            .flatten()
            .filter(|&n| n > 0)
            .collect();
        frame_counts.sort_unstable();
        frame_counts.dedup();
        // Samples with no samples-per-channel still take their room in a frame.
        let stray = if h.analog_per_frame == 0 {
            h.analog_total * word
        } else {
            0
        };
        let bytes_of = |points: usize, channels: usize, per: usize| word * (4 * points + channels * per) + stray;
        let header = (h.analog_per_frame > 0 && h.analog_total.is_multiple_of(h.analog_per_frame))
            .then(|| (h.analog_total / h.analog_per_frame, h.analog_per_frame));
        let mut analog: Vec<(usize, usize, &str)> = Vec::new();
        if h.analog_total == 0 || h.analog_per_frame == 0 {
            analog.push((0, h.analog_per_frame, ""));
        } else {
            if let Some((c, p)) = header
                && d.analog_used.is_none_or(|u| u == c)
            {
                analog.push((c, p, ""));
            }
            if let Some(u) = d.analog_used.filter(|&u| u > 0) {
                analog.push((
                    u,
                    h.analog_per_frame,
                    "ANALOG:USED channels at the header's samples per channel",
                ));
                if let Some(r) = d.analog_ratio.filter(|&r| r > 0) {
                    analog.push((
                        u,
                        r,
                        "ANALOG:USED channels at ANALOG:RATE / POINT:RATE samples per channel",
                    ));
                }
            }
            if let Some((c, p)) = header {
                analog.push((c, p, "the header's channels (ANALOG:USED disagrees)"));
            }
        }
        let mut points = vec![h.n_points];
        if let Some(u) = d.points_used.filter(|&u| u != h.n_points) {
            points.insert(0, u);
        }
        // Every reading the candidates allow, in order of preference; the first whose frames
        // fill the data section to its last block wins, else the header's own (a file that
        // is cut, or padded, is then judged on the header's layout alone).
        let combos: Vec<(usize, usize, usize, &str)> = points
            .iter()
            .flat_map(|&n| analog.iter().map(move |&(c, p, how)| (n, c, p, how)))
            .collect();
        let exact = |&&(n, c, p, _): &&(usize, usize, usize, &str)| {
            let bpf = bytes_of(n, c, p);
            bpf > 0
                && frame_counts
                    .iter()
                    .any(|&f| available >= bpf * f && available - bpf * f < 512 + bpf)
        };
        let chosen = combos.iter().find(exact).copied();
        let (n_points, analog_channels, analog_per_frame) = match chosen {
            Some((n, c, p, how)) => {
                if n != h.n_points {
                    notes.push(format!(
                        "header word 2 gives {} points, POINT:USED {n}: {n} read (the data section holds them)",
                        h.n_points
                    ));
                }
                if !how.is_empty() {
                    notes.push(format!(
                        "header words 3 and 10 give {} analog samples per frame at {} per channel, ANALOG:USED {}: read as {c} channels × {p} samples ({how}), which the data section holds",
                        h.analog_total,
                        h.analog_per_frame,
                        d.analog_used.map_or("absent".to_string(), |u| u.to_string()),
                    ));
                }
                (n, c, p)
            }
            None if header.is_none() && h.analog_total > 0 && h.analog_per_frame > 0 => {
                return Err(Error::format(
                    path,
                    "header words 3 and 10",
                    format!(
                        "{} analog samples per frame is not a multiple of {} samples per channel, and no channel count the parameters give fits the data section",
                        h.analog_total, h.analog_per_frame
                    ),
                ));
            }
            None => {
                let (c, p) = header.unwrap_or((0, h.analog_per_frame));
                if let Some(used) = d.analog_used
                    && h.analog_total > 0
                    && h.analog_per_frame > 0
                    && used != c
                {
                    return Err(Error::format(
                        path,
                        "parameter ANALOG:USED",
                        format!(
                            "{used} channels, but the header gives {} samples per frame at {} per channel",
                            h.analog_total, h.analog_per_frame
                        ),
                    ));
                }
                (h.n_points, c, p)
            }
        };
        let bytes_per_frame = bytes_of(n_points, analog_channels, analog_per_frame);
        // A frame of no bytes would let any frame count pass the size check below (and
        // every per-frame table be sized from a number alone).
        if bytes_per_frame == 0 {
            return Err(Error::format(
                path,
                "header words 2-3",
                format!(
                    "no points and no analog channels: the {} frame(s) it declares hold no data",
                    d.frames
                ),
            ));
        }
        let frames = frames_held(path, h, d, &frame_counts, available, bytes_per_frame, notes)?;
        Ok(Layout {
            is_float,
            word,
            n_points,
            analog_channels,
            analog_per_frame,
            bytes_per_frame,
            dstart,
            frames,
        })
    }
}

/// The frames a data section of `available` bytes holds at `bytes_per_frame`: the largest of
/// the declared counts it holds, or — the last frames cut short, at most 1 % of them or one —
/// the complete ones (see [`Layout::check`]).
fn frames_held(
    path: &Path,
    h: &Header,
    d: &Declared,
    frame_counts: &[usize],
    available: usize,
    bytes_per_frame: usize,
    notes: &mut Vec<String>,
) -> Result<usize> {
    let fewest = frame_counts.first().copied().unwrap_or(1);
    let tolerance = (d.frames / 100).max(1);
    let held = available / bytes_per_frame;
    let most = frame_counts.last().copied().unwrap_or(d.frames);
    let frames = match frame_counts.iter().rev().find(|&&n| n <= held) {
        Some(&n) => {
            if n < most {
                notes.push(format!(
                        "the header gives {} frames, POINT:FRAMES {}, TRIAL:ACTUAL_*_FIELD up to {}; the data section holds {held}: {n} read",
                        d.header_frames,
                        d.point_frames.map_or("absent".to_string(), |p| p.to_string()),
                        d.frames
                    ));
            }
            n
        }
        None if held > 0 && fewest - held <= tolerance => {
            notes.push(format!(
                    "data section: the last {} of {fewest} frames are cut short (the file ends {} bytes into them): {held} complete frames read",
                    fewest - held,
                    available - held * bytes_per_frame
                ));
            held
        }
        None => {
            return Err(Error::format(
                path,
                "data section",
                format!(
                    "truncated: {} frames need {} bytes from block {}, the file holds {available}",
                    fewest,
                    fewest.saturating_mul(bytes_per_frame),
                    h.data_block
                ),
            ));
        }
    };
    Ok(frames)
}

/// The points ([x, y, z, residual] per frame) and raw analog samples of the data section.
fn read_data(
    buf: &[u8],
    processor: Processor,
    h: &Header,
    l: &Layout,
    frames: usize,
    unsigned_analog: bool,
) -> (Vec<Vec<[f32; 4]>>, Vec<Vec<f32>>) {
    let (word, is_float) = (l.word, l.is_float);
    let scale_abs = h.scale.abs();
    let mut points = vec![Vec::with_capacity(frames); l.n_points];
    let mut analog_raw = vec![Vec::with_capacity(frames * l.analog_per_frame); l.analog_channels];
    let read_word = |pos: usize| -> f32 {
        let b = &buf[pos..pos + word];
        if is_float {
            decode_f32(processor, [b[0], b[1], b[2], b[3]])
        } else {
            let v = match processor {
                Processor::Mips => i16::from_be_bytes([b[0], b[1]]),
                _ => i16::from_le_bytes([b[0], b[1]]),
            };
            v as f32
        }
    };
    for f in 0..frames {
        let base = l.dstart + f * l.bytes_per_frame;
        for (p, track) in points.iter_mut().enumerate() {
            let o = base + p * 4 * word;
            let (x, y, z, w) = (
                read_word(o),
                read_word(o + word),
                read_word(o + 2 * word),
                read_word(o + 3 * word),
            );
            let wi = w.round() as i32 as i16; // cameras (high byte) | residual (low byte)
            let residual = if wi < 0 { -1.0 } else { (wi & 0xff) as f32 * scale_abs };
            let s = if is_float { 1.0 } else { scale_abs };
            track.push([x * s, y * s, z * s, residual]);
        }
        let abase = base + 4 * l.n_points * word;
        for s in 0..l.analog_per_frame {
            for (c, ch) in analog_raw.iter_mut().enumerate() {
                let o = abase + (s * l.analog_channels + c) * word;
                let mut v = read_word(o);
                if unsigned_analog && !is_float {
                    v = (v as i16 as u16) as f32;
                }
                ch.push(v);
            }
        }
    }
    (points, analog_raw)
}

/// A name as read from a file, fit for a message: bytes outside printable ASCII escaped
/// (`\xNN`), so that no error or warning ever carries raw binary.
pub(crate) fn printable(bytes: &[u8]) -> String {
    let mut s = String::with_capacity(bytes.len());
    for &b in bytes {
        if b.is_ascii_graphic() || b == b' ' {
            s.push(b as char);
        } else {
            s.push_str(&format!("\\x{b:02x}"));
        }
    }
    s
}

/// Whether a group or parameter name is one a writer could have meant: the C3D manual's
/// names are upper-case letters, digits and underscores; spaces and lower case occur.
fn plausible_name(bytes: &[u8]) -> bool {
    !bytes.is_empty()
        && bytes
            .iter()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b' ' | b'-' | b'.'))
}

type Params = BTreeMap<String, BTreeMap<String, Param>>;

/// The parameter section: groups and parameters, with the notes of what was tolerated.
///
/// The section ends at the record whose offset is 0 (or whose name length is 0), as the
/// manual says; careful readers also stop, keeping what came before, at a record whose next
/// offset points past the section (its size is parameter-section byte 3, in 512-byte
/// blocks, or up to the data section), at a negative offset, or at a record whose name is
/// not a name (binary): the files of the c3d.org suite that end so are otherwise sound.
fn parse_params(r: &Reader, pstart: usize, data_block: usize) -> Result<(Params, Vec<String>)> {
    let mut groups: BTreeMap<i8, String> = BTreeMap::new();
    let mut raw: Vec<(i8, String, Param)> = Vec::new();
    let mut notes = Vec::new();
    let mut pos = pstart + 4;
    let declared_blocks = r.buf.get(pstart + 2).copied().unwrap_or(0) as usize;
    let by_blocks = pstart + declared_blocks.max(1) * 512;
    let by_data = if data_block >= 2 && (data_block - 1) * 512 > pstart {
        (data_block - 1) * 512
    } else {
        0
    };
    let end = r.buf.len().min(by_blocks.max(by_data));
    let stop = |why: String, notes: &mut Vec<String>| {
        notes.push(format!("parameter section: {why}; the parameters before it are kept"));
    };
    for _ in 0..100_000 {
        if pos >= end {
            break;
        }
        let name_len = r.i8(pos, "parameter section")?;
        if name_len == 0 {
            break;
        }
        let id = r.i8(pos + 1, "parameter section")?;
        let n = name_len.unsigned_abs() as usize;
        let Some(name_bytes) = r.buf.get(pos + 2..pos + 2 + n) else {
            if raw.is_empty() {
                return Err(Error::format(
                    r.path,
                    "parameter section",
                    format!("name at byte {} runs past the end of the file", pos + 2),
                ));
            }
            stop(
                format!("the record at byte {pos} runs past the end of the file"),
                &mut notes,
            );
            break;
        };
        if !plausible_name(name_bytes) {
            if raw.is_empty() && groups.is_empty() {
                return Err(Error::format(
                    r.path,
                    "parameter section",
                    format!(
                        "the first record's name '{}' is not a name (corrupt parameter block)",
                        printable(name_bytes)
                    ),
                ));
            }
            stop(
                format!("a record at byte {pos} has no name ('{}')", printable(name_bytes)),
                &mut notes,
            );
            break;
        }
        let name = String::from_utf8_lossy(name_bytes).trim().to_ascii_uppercase();
        let off_pos = pos + 2 + n;
        let at_s = if id < 0 {
            format!("group {name}")
        } else {
            let g = groups.get(&(-id)).cloned().unwrap_or_else(|| format!("#{id}"));
            format!("parameter {g}:{name}")
        };
        let at = || at_s.clone();
        let offset = r.i16(off_pos, &at())?;
        if id < 0 {
            groups.insert(id, name.clone());
        } else if id > 0 {
            let t = r.i8(off_pos + 2, &at())?;
            let nd = r.u8(off_pos + 3, &at())? as usize;
            let mut dims = Vec::with_capacity(nd);
            for d in 0..nd {
                dims.push(r.u8(off_pos + 4 + d, &at())? as usize);
            }
            let count: usize = dims.iter().product::<usize>().max(if nd == 0 { 1 } else { 0 });
            let dpos = off_pos + 4 + nd;
            let elem = match t {
                -1 | 1 => 1,
                2 => 2,
                4 => 4,
                x => {
                    return Err(Error::format(
                        r.path,
                        at(),
                        format!("data type {x} (expected -1 char, 1 byte, 2 integer or 4 float)"),
                    ));
                }
            };
            if dpos + count * elem > r.buf.len() {
                return Err(Error::format(
                    r.path,
                    at(),
                    format!("{count} values of {elem} bytes run past the end of the file"),
                ));
            }
            let data = match t {
                -1 => ParamData::Char(r.buf[dpos..dpos + count].to_vec()),
                1 => ParamData::Byte(r.buf[dpos..dpos + count].to_vec()),
                2 => ParamData::Int((0..count).map(|i| r.i16(dpos + 2 * i, "")).collect::<Result<_>>()?),
                _ => ParamData::Float((0..count).map(|i| r.f32(dpos + 4 * i, "")).collect::<Result<_>>()?),
            };
            raw.push((id, name, Param { dims, data }));
        }
        if offset == 0 {
            break;
        }
        if offset < 0 {
            if raw.is_empty() {
                return Err(Error::format(
                    r.path,
                    at(),
                    format!("negative offset {offset} to the next parameter"),
                ));
            }
            stop(
                format!("{} gives a negative offset {offset} to the next record", at()),
                &mut notes,
            );
            break;
        }
        let next = off_pos + offset as usize;
        if next >= end {
            if next > end + 512 {
                notes.push(format!(
                    "parameter section: {} points {} bytes past the section's end; taken as the last parameter",
                    at(),
                    next - end
                ));
            }
            break;
        }
        pos = next;
    }
    let mut out: Params = BTreeMap::new();
    for (id, name, p) in raw {
        let g = groups.get(&(-id)).cloned().unwrap_or_else(|| format!("GROUP{id}"));
        out.entry(g).or_default().insert(name, p);
    }
    if out.is_empty() {
        notes.push(
            "parameter section: no parameters (the section is empty): points and analog channels as the header gives them, labels numbered"
                .to_string(),
        );
    }
    Ok((out, notes))
}

fn parse_header_events(r: &Reader) -> Result<Vec<(f32, String)>> {
    let key = r.u16(298, "header word 150")?;
    let n = r.u16(300, "header word 151")? as usize;
    if key != 12345 || n == 0 || n > 18 {
        return Ok(vec![]);
    }
    let mut ev = Vec::new();
    for i in 0..n {
        let t = r.f32(304 + 4 * i, "header events")?;
        let label = String::from_utf8_lossy(&r.buf[396 + 4 * i..400 + 4 * i])
            .trim()
            .to_string();
        ev.push((t, label));
    }
    Ok(ev)
}

impl C3dFile {
    /// A parameter by group and name (case-insensitive).
    pub fn param(&self, group: &str, name: &str) -> Option<&Param> {
        self.params
            .get(&group.to_ascii_uppercase())
            .and_then(|g| g.get(&name.to_ascii_uppercase()))
    }

    fn strings_with_continuations(&self, group: &str, name: &str) -> Vec<String> {
        let mut out = self.param(group, name).map(Param::strings).unwrap_or_default();
        for k in 2..10 {
            match self.param(group, &format!("{name}{k}")) {
                Some(p) => out.extend(p.strings()),
                None => break,
            }
        }
        out
    }

    fn numbers_with_continuations(&self, group: &str, name: &str) -> Vec<f64> {
        let mut out = self.param(group, name).map(Param::numbers).unwrap_or_default();
        for k in 2..10 {
            match self.param(group, &format!("{name}{k}")) {
                Some(p) => out.extend(p.numbers()),
                None => break,
            }
        }
        out
    }

    /// Point labels (POINT:LABELS, LABELS2, ...), one per stored point.
    pub fn point_labels(&self) -> Vec<String> {
        let mut l = self.strings_with_continuations("POINT", "LABELS");
        l.truncate(self.n_points);
        while l.len() < self.n_points {
            l.push(format!("POINT{}", l.len() + 1));
        }
        l
    }

    /// Analog channel labels.
    pub fn analog_labels(&self) -> Vec<String> {
        let mut l = self.strings_with_continuations("ANALOG", "LABELS");
        let n = self.analog_raw.len();
        l.truncate(n);
        while l.len() < n {
            l.push(format!("A{}", l.len() + 1));
        }
        l
    }

    /// Analog channel descriptions (ANALOG:DESCRIPTIONS), trimmed; empty where absent.
    pub fn analog_descriptions(&self) -> Vec<String> {
        let mut d: Vec<String> = self
            .strings_with_continuations("ANALOG", "DESCRIPTIONS")
            .into_iter()
            .map(|s| s.trim().to_string())
            .collect();
        d.resize(self.analog_raw.len(), String::new());
        d
    }

    /// Analog channel units.
    pub fn analog_units(&self) -> Vec<String> {
        let mut u = self.strings_with_continuations("ANALOG", "UNITS");
        u.resize(self.analog_raw.len(), String::new());
        u
    }

    /// Analog rate (Hz).
    pub fn analog_rate(&self) -> f64 {
        self.param("ANALOG", "RATE")
            .and_then(Param::scalar)
            .filter(|r| *r > 0.0)
            .unwrap_or(self.frame_rate * self.analog_per_frame as f64)
    }

    /// Analog values in physical units: (raw − OFFSET) × SCALE × GEN_SCALE. A channel past
    /// the end of a short ANALOG:SCALE or ANALOG:OFFSET takes the manual's defaults, scale 1
    /// and offset 0 (said by [`C3dFile::analog_parameter_notes`]).
    pub fn analog_scaled(&self) -> Result<Vec<Vec<f64>>> {
        let gen_scale = self
            .param("ANALOG", "GEN_SCALE")
            .and_then(Param::scalar)
            .filter(|g| g.is_finite())
            .unwrap_or(1.0);
        let scales = self.numbers_with_continuations("ANALOG", "SCALE");
        let offsets = self.numbers_with_continuations("ANALOG", "OFFSET");
        let unsigned = self
            .param("ANALOG", "FORMAT")
            .map(|p| {
                p.strings()
                    .first()
                    .map(|s| s.eq_ignore_ascii_case("UNSIGNED"))
                    .unwrap_or(false)
            })
            .unwrap_or(false);
        Ok(self
            .analog_raw
            .iter()
            .enumerate()
            .map(|(c, raw)| {
                let offset = offsets.get(c).copied().unwrap_or(0.0);
                let off = if unsigned { offset as i16 as u16 as f64 } else { offset };
                let k = scales.get(c).copied().unwrap_or(1.0) * gen_scale;
                raw.iter().map(|&v| (v as f64 - off) * k).collect()
            })
            .collect())
    }

    /// What a short ANALOG:SCALE / ANALOG:OFFSET list left to the defaults.
    pub fn analog_parameter_notes(&self) -> Vec<String> {
        let n = self.analog_raw.len();
        let mut notes = Vec::new();
        for (name, default) in [("SCALE", "1"), ("OFFSET", "0")] {
            let have = self.numbers_with_continuations("ANALOG", name).len();
            if n > 0 && have < n {
                notes.push(format!(
                    "parameter ANALOG:{name}: {have} values for {n} analog channels; channels {}–{n} take the default {name} {default}",
                    have + 1
                ));
            }
        }
        notes
    }

    /// POINT:UNITS as stored (trimmed), when present and not empty.
    fn point_units_text(&self) -> Option<String> {
        let u = self.param("POINT", "UNITS").map(Param::strings)?.into_iter().next()?;
        (!u.is_empty()).then_some(u)
    }

    /// A unit name cut short by its parameter's dimension ('mete', 'millim'): the unit it
    /// begins (at least three letters, or 'mi'/'ce'), with the note that says so.
    fn unit_by_prefix(u: &str) -> Option<LengthUnit> {
        let l = u.trim().to_ascii_lowercase();
        if l.len() < 2 || !l.chars().all(|c| c.is_ascii_alphabetic()) {
            return None;
        }
        [
            ("millimeters", LengthUnit::Mm),
            ("millimetres", LengthUnit::Mm),
            ("centimeters", LengthUnit::Cm),
            ("centimetres", LengthUnit::Cm),
            ("meters", LengthUnit::M),
            ("metres", LengthUnit::M),
        ]
        .into_iter()
        .find(|(full, _)| full.starts_with(&l) && (l.len() >= 3 || l == "mi" || l == "ce"))
        .map(|(_, unit)| unit)
    }

    /// The note for a POINT:UNITS read by prefix.
    fn point_units_note(&self) -> Option<String> {
        let u = self.point_units_text()?;
        if LengthUnit::parse(&u).is_some() {
            return None;
        }
        Self::unit_by_prefix(&u).map(|unit| {
            format!(
                "parameter POINT:UNITS '{}' read as {} (a unit name cut short by its dimension)",
                printable(u.as_bytes()),
                unit.name()
            )
        })
    }

    /// Length unit of POINT data (and of FORCE_PLATFORM geometry).
    pub fn point_units(&self) -> Result<LengthUnit> {
        let Some(u) = self.point_units_text() else {
            return Ok(LengthUnit::Mm);
        };
        LengthUnit::parse(&u)
            .or_else(|| Self::unit_by_prefix(&u))
            .ok_or_else(|| {
                Error::format(
                    &self.path,
                    "parameter POINT:UNITS",
                    format!(
                        "unknown length unit '{}' (expected mm, cm or m)",
                        printable(u.as_bytes())
                    ),
                )
            })
    }

    /// Labels of vendor model outputs (POINT:ANGLES, FORCES, MOMENTS, POWERS, ...).
    pub fn model_output_labels(&self) -> HashSet<String> {
        let mut s = HashSet::new();
        for g in [
            "ANGLES",
            "FORCES",
            "MOMENTS",
            "POWERS",
            "SCALARS",
            "REACTIONS",
            "MODELED_MARKERS",
        ] {
            if let Some(p) = self.param("POINT", g) {
                s.extend(p.strings().into_iter().filter(|x| !x.is_empty()));
            }
        }
        s
    }
}

/// A C3D file interpreted as a trial's raw content (lab frame of the file, SI units).
#[derive(Debug)]
pub struct C3dTrial {
    pub rate_hz: f64,
    pub first_frame: u32,
    pub frames: usize,
    pub units: LengthUnit,
    pub points: SortedPoints,
    pub plates: Vec<ForcePlate>,
    pub events: Vec<Event>,
    /// The numeric PROCESSING (and SUBJECTS) parameters by name, as stored: the subject's
    /// values under whatever names the capture software used (see `trial::subject`).
    pub subject_params: Vec<(String, f64)>,
    /// The subjects the file names (SUBJECTS:NAMES), and the one whose markers were read.
    pub subjects: Vec<String>,
    /// Vendor model outputs with their stored values.
    pub outputs: Vec<super::ModelOutput>,
    pub warnings: Vec<String>,
}

/// Read and interpret a C3D file.
pub fn read(path: &Path) -> Result<C3dTrial> {
    read_with(path, true, None)
}

/// Read a C3D file; `zero_baseline`: remove each plate's FORCE_PLATFORM:ZERO baseline (the
/// C3D standard's; OpenSim's reader, ezc3d, does not).
/// `subject`: the subject whose markers to read when the file holds several (their labels
/// prefixed `NAME:`); a single subject's prefix is stripped whatever it is.
pub(crate) fn read_with(path: &Path, zero_baseline: bool, subject: Option<&str>) -> Result<C3dTrial> {
    let f = read_file(path)?;
    interpret_with(&f, zero_baseline, subject)
}

/// Interpret a parsed C3D file.
pub fn interpret(f: &C3dFile) -> Result<C3dTrial> {
    interpret_with(f, true, None)
}

/// The subjects a file names and their label prefixes (SUBJECTS:NAMES, LABEL_PREFIXES; else
/// the `NAME:` prefixes its point labels carry).
fn subjects_of(f: &C3dFile, labels: &[String]) -> Vec<(String, String)> {
    let names = f.param("SUBJECTS", "NAMES").map(Param::strings).unwrap_or_default();
    let prefixes = f
        .param("SUBJECTS", "LABEL_PREFIXES")
        .map(Param::strings)
        .unwrap_or_default();
    let mut out: Vec<(String, String)> = names
        .iter()
        .enumerate()
        .filter(|(_, n)| !n.trim().is_empty())
        .map(|(i, n)| {
            (
                n.trim().to_string(),
                prefixes.get(i).map(|p| p.trim().to_string()).unwrap_or_default(),
            )
        })
        .collect();
    if out.iter().all(|(_, p)| p.is_empty()) {
        // Prefixes without SUBJECTS:LABEL_PREFIXES (older Vicon files): the labels' own.
        let mut seen: Vec<String> = Vec::new();
        for l in labels {
            if let Some((p, rest)) = l.split_once(':')
                && !p.is_empty()
                && !rest.is_empty()
                && !seen.contains(&p.to_string())
            {
                seen.push(p.to_string());
            }
        }
        let prefixed = labels.iter().filter(|l| l.contains(':')).count();
        if !seen.is_empty() && 2 * prefixed > labels.len() {
            if out.len() == 1 && seen.len() == 1 {
                out[0].1 = format!("{}:", seen[0]);
            } else {
                out = seen.into_iter().map(|p| (p.clone(), format!("{p}:"))).collect();
            }
        }
    }
    out
}

/// The labels with the chosen subject's prefix stripped, and which points to keep (a
/// capture of several subjects keeps the chosen one's).
fn unprefixed(f: &C3dFile, labels: &[String], subject: Option<&str>) -> Result<(Vec<String>, Vec<bool>, Vec<String>)> {
    let subjects = subjects_of(f, labels);
    let names: Vec<String> = subjects.iter().map(|(n, _)| n.clone()).collect();
    let with_prefix: Vec<&(String, String)> = subjects.iter().filter(|(_, p)| !p.is_empty()).collect();
    let chosen: Option<&(String, String)> = match (with_prefix.len(), subject) {
        (0, _) => None,
        (_, Some(want)) => Some(
            with_prefix
                .iter()
                .find(|(n, _)| n.eq_ignore_ascii_case(want))
                .copied()
                .ok_or_else(|| {
                    Error::format(
                        &f.path,
                        "parameter SUBJECTS:NAMES",
                        format!("no subject '{want}': the capture holds {}", names.join(", ")),
                    )
                })?,
        ),
        (1, None) => Some(with_prefix[0]),
        (_, None) => {
            return Err(Error::format(
                &f.path,
                "parameter SUBJECTS:NAMES",
                format!(
                    "the capture holds several subjects ({}): choose one with --subject NAME or [subject] name in a manifest",
                    names.join(", ")
                ),
            ));
        }
    };
    let Some((name, prefix)) = chosen else {
        return Ok((labels.to_vec(), vec![true; labels.len()], names));
    };
    let others: Vec<&String> = with_prefix.iter().filter(|(n, _)| n != name).map(|(_, p)| p).collect();
    let keep: Vec<bool> = labels
        .iter()
        .map(|l| !others.iter().any(|p| l.starts_with(p.as_str())))
        .collect();
    let stripped = labels
        .iter()
        .map(|l| l.strip_prefix(prefix.as_str()).unwrap_or(l).to_string())
        .collect();
    Ok((stripped, keep, vec![name.clone()]))
}

/// The numeric parameters of the PROCESSING and SUBJECTS groups, by name.
fn subject_params(f: &C3dFile) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for g in ["SUBJECTS", "PROCESSING"] {
        if let Some(params) = f.params.get(g) {
            for (name, p) in params {
                if let (ParamData::Int(_) | ParamData::Float(_) | ParamData::Byte(_), Some(v)) = (&p.data, p.scalar()) {
                    out.push((name.clone(), v));
                }
            }
        }
    }
    out
}

/// Interpret a parsed C3D file (see [`read_with`]).
pub(crate) fn interpret_with(f: &C3dFile, zero_baseline: bool, subject: Option<&str>) -> Result<C3dTrial> {
    let units = f.point_units()?;
    let k = units.to_m();
    let raw_labels = f.point_labels();
    let (labels, keep, subjects) = unprefixed(f, &raw_labels, subject)?;
    let own_name = |l: &str| -> String {
        match &subjects[..] {
            [one] => l.strip_prefix(&format!("{one}:")).unwrap_or(l).to_string(),
            _ => l.to_string(),
        }
    };
    let data: Vec<Vec<Vec3>> = f
        .points
        .iter()
        .map(|track| {
            track
                .iter()
                .map(|p| {
                    let v = Vec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                    if p[3] < 0.0 || v == Vec3::zeros() || !crate::math::is_finite3(&v) {
                        nan3()
                    } else {
                        v * k
                    }
                })
                .collect()
        })
        .collect();
    // Model outputs keep their stored values (degrees, N·mm/kg, W/kg, ...).
    let mut outputs = Vec::new();
    for (group, kind, units) in [
        ("ANGLES", super::OutputKind::Angle, "ANGLE_UNITS"),
        ("FORCES", super::OutputKind::Force, "FORCE_UNITS"),
        ("MOMENTS", super::OutputKind::Moment, "MOMENT_UNITS"),
        ("POWERS", super::OutputKind::Power, "POWER_UNITS"),
    ] {
        let unit = f
            .param("POINT", units)
            .and_then(|p| p.strings().into_iter().next())
            .unwrap_or_default();
        let names = f.param("POINT", group).map(Param::strings).unwrap_or_default();
        for name in names.into_iter().filter(|n| !n.is_empty()) {
            let Some(i) = raw_labels.iter().position(|l| l.trim() == name) else {
                continue;
            };
            let name = own_name(&name);
            let values = f.points[i]
                .iter()
                .map(|p| {
                    let v = Vec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                    if p[3] < 0.0 { nan3() } else { v }
                })
                .collect();
            outputs.push(super::ModelOutput {
                name,
                kind,
                unit: unit.trim().to_string(),
                values,
            });
        }
    }
    // Another subject's points are not this trial's.
    let (labels, data): (Vec<String>, Vec<Vec<Vec3>>) = labels
        .into_iter()
        .zip(data)
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(ld, _)| ld)
        .unzip();
    let model_outputs: std::collections::HashSet<String> =
        f.model_output_labels().into_iter().map(|l| own_name(&l)).collect();
    let mut points = sort_points(&labels, data, &model_outputs);
    let mut warnings = f.notes.clone();
    warnings.append(&mut points.warnings);
    let plates = read_plates(f, units, zero_baseline, &mut warnings)?;
    let events = read_events(f, &mut warnings);
    Ok(C3dTrial {
        subject_params: subject_params(f),
        subjects,
        outputs,
        rate_hz: f.frame_rate,
        first_frame: f.first_frame,
        frames: f.frames,
        units,
        points,
        plates,
        events,
        warnings,
    })
}

fn moment_unit_factor(unit: &str) -> Option<f64> {
    let u: String = unit
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_lowercase();
    match u.as_str() {
        "nmm" => Some(1e-3),
        "nm" => Some(1.0),
        "ncm" => Some(1e-2),
        _ => None,
    }
}

/// FORCE_PLATFORM parameters of a file with `used` plates, checked for their sizes.
struct PlateParams<'a> {
    used: usize,
    types: Vec<f64>,
    channels: Vec<f64>,
    per_plate: usize,
    corners: Vec<f64>,
    origins: Vec<f64>,
    cal: Option<&'a Param>,
    zero: Vec<f64>,
}

impl<'a> PlateParams<'a> {
    /// None when the file says it has no plates.
    fn read(f: &'a C3dFile) -> Result<Option<PlateParams<'a>>> {
        let used = match f.param("FORCE_PLATFORM", "USED").and_then(Param::scalar) {
            Some(u) if u >= 1.0 => u as usize,
            _ => return Ok(None),
        };
        let path = &f.path;
        let need = |name: &str| {
            f.param("FORCE_PLATFORM", name).ok_or_else(|| {
                Error::format(
                    path,
                    format!("parameter FORCE_PLATFORM:{name}"),
                    format!("missing (FORCE_PLATFORM:USED = {used})"),
                )
            })
        };
        let types = need("TYPE")?.numbers();
        let channel_p = need("CHANNEL")?;
        let p = PlateParams {
            used,
            types,
            per_plate: channel_p.dims.first().copied().unwrap_or(6).max(1),
            channels: channel_p.numbers(),
            corners: need("CORNERS")?.numbers(),
            origins: need("ORIGIN")?.numbers(),
            cal: f.param("FORCE_PLATFORM", "CAL_MATRIX"),
            zero: f
                .param("FORCE_PLATFORM", "ZERO")
                .map(Param::numbers)
                .unwrap_or_default(),
        };
        let short = |what: &str, have: usize, need: usize, each: &str| {
            (have < need).then(|| {
                Error::format(
                    path,
                    format!("parameter FORCE_PLATFORM:{what}"),
                    format!("{have} values for {used} plates{each}"),
                )
            })
        };
        let checks = [
            short("TYPE", p.types.len(), used, ""),
            short("CORNERS", p.corners.len(), 12 * used, " (need 12 each)"),
            short("ORIGIN", p.origins.len(), 3 * used, " (need 3 each)"),
            short("CHANNEL", p.channels.len(), p.per_plate * used, ""),
        ];
        match checks.into_iter().flatten().next() {
            Some(e) => Err(e),
            None => Ok(Some(p)),
        }
    }

    /// Plate `i`'s analog channels (0-based), `nch` of them.
    fn channels_of(&self, path: &Path, i: usize, name: &str, ty: i64, analog_channels: usize) -> Result<Vec<usize>> {
        let nch = if ty == 3 { 8 } else { 6 };
        if self.per_plate < nch {
            return Err(Error::format(
                path,
                "parameter FORCE_PLATFORM:CHANNEL",
                format!(
                    "{name} (TYPE {ty}) needs {nch} channels, the parameter has {}",
                    self.per_plate
                ),
            ));
        }
        (0..nch)
            .map(|j| {
                let c = self.channels[i * self.per_plate + j] as i64;
                if c < 1 || c as usize > analog_channels {
                    return Err(Error::format(
                        path,
                        "parameter FORCE_PLATFORM:CHANNEL",
                        format!(
                            "{name} channel {} = {c}, but the file has {analog_channels} analog channels",
                            j + 1
                        ),
                    ));
                }
                Ok(c as usize - 1)
            })
            .collect()
    }

    /// Plate `i`'s TYPE-4 calibration matrix (stored column-major: (r, c) at c·6 + r).
    fn cal_matrix(&self, path: &Path, i: usize, name: &str) -> Result<[[f64; 6]; 6]> {
        let p = self.cal.ok_or_else(|| {
            Error::format(
                path,
                "parameter FORCE_PLATFORM:CAL_MATRIX",
                format!("missing, but {name} is TYPE 4"),
            )
        })?;
        let v = p.numbers();
        // One 6×6 block per plate, in plate order.
        if v.len() < 36 * (i + 1) {
            return Err(Error::format(
                path,
                "parameter FORCE_PLATFORM:CAL_MATRIX",
                format!("{} values; {name} needs block {}", v.len(), i + 1),
            ));
        }
        Ok(std::array::from_fn(|r| {
            std::array::from_fn(|cc| v[36 * i + cc * 6 + r])
        }))
    }
}

/// Where a plate lies in the lab (m): its corners, the origin of its sensors below the
/// surface (plate axes), its axes as columns, the surface centre and half sizes.
struct PlateGeometry {
    corners: [Vec3; 4],
    origin: Vec3,
    rot: Mat3,
    centre: Vec3,
    half: (f64, f64),
}

impl PlateGeometry {
    fn of(
        p: &PlateParams,
        path: &Path,
        i: usize,
        name: &str,
        ty: i64,
        k: f64,
        notes: &mut Vec<String>,
    ) -> Result<PlateGeometry> {
        let (corners, origins) = (&p.corners, &p.origins);
        let c: [Vec3; 4] = std::array::from_fn(|j| {
            Vec3::new(
                corners[12 * i + 3 * j],
                corners[12 * i + 3 * j + 1],
                corners[12 * i + 3 * j + 2],
            ) * k
        });
        let mut origin = Vec3::new(origins[3 * i], origins[3 * i + 1], origins[3 * i + 2]) * k;
        if ty == 1 {
            origin.x = 0.0;
            origin.y = 0.0;
        }
        if origin.z > 0.0 {
            notes.push(format!(
                "FORCE_PLATFORM:ORIGIN stored with z = +{:.2} mm; taken as the usual negative (origin below the surface)",
                origin.z * 1e3
            ));
            // The whole vector was written with the opposite convention; for Kistler
            // (TYPE 3) x and y are the sensor offsets a, b and keep their sign.
            if ty == 3 {
                origin.z = -origin.z;
            } else {
                origin = -origin;
            }
        }
        // Plate axes in the lab (C3D: corner 1 +x+y, 2 −x+y, 3 −x−y, 4 +x−y).
        let ax = c[0] - c[1];
        let ay0 = c[0] - c[3];
        let az = ax.cross(&ay0);
        let ay = az.cross(&ax);
        let (Some(ax), Some(ay), Some(az)) = (crate::math::unit(&ax), crate::math::unit(&ay), crate::math::unit(&az))
        else {
            return Err(Error::format(
                path,
                "parameter FORCE_PLATFORM:CORNERS",
                format!("{name}: corners do not span a plate"),
            ));
        };
        Ok(PlateGeometry {
            corners: c,
            origin,
            rot: Mat3::from_columns(&[ax, ay, az]),
            centre: (c[0] + c[1] + c[2] + c[3]) / 4.0,
            half: (0.5 * (c[0] - c[1]).norm(), 0.5 * (c[0] - c[3]).norm()),
        })
    }
}

fn read_plates(
    f: &C3dFile,
    units: LengthUnit,
    zero_baseline: bool,
    warnings: &mut Vec<String>,
) -> Result<Vec<ForcePlate>> {
    let Some(params) = PlateParams::read(f)? else {
        return Ok(vec![]);
    };
    let analog = f.analog_scaled()?;
    let analog_units = f.analog_units();
    let n_samples = analog.first().map_or(0, Vec::len);
    let k = units.to_m();
    let mut plates = Vec::new();
    for i in 0..params.used {
        let ty = params.types[i] as i64;
        let name = format!("FP{}", i + 1);
        if !(1..=4).contains(&ty) {
            warnings.push(format!(
                "{name}: force platform TYPE {ty} is not supported (1–4); plate ignored"
            ));
            continue;
        }
        // A plate whose parameters are incomplete is left out, said; the others are read.
        let mut notes = Vec::new();
        let layout = (|| -> Result<_> {
            let ch = params.channels_of(&f.path, i, &name, ty, analog.len())?;
            let g = PlateGeometry::of(&params, &f.path, i, &name, ty, k, &mut notes)?;
            let cal_m = if ty == 4 {
                Some(params.cal_matrix(&f.path, i, &name)?)
            } else {
                None
            };
            Ok((ch, g, cal_m))
        })();
        let (ch, g, cal_m) = match layout {
            Ok(l) => l,
            Err(e) => {
                let why = match &e {
                    Error::Format { at, message, .. } => format!("{at}: {message}"),
                    other => other.to_string(),
                };
                warnings.push(format!("{name}: {why}; plate ignored (the other plates are read)"));
                continue;
            }
        };
        // Moment units from the moment channels (after calibration for TYPE 4).
        let mut m_factor = 1e-3;
        if ty != 3 {
            let u = &analog_units[ch[3]];
            match moment_unit_factor(u) {
                Some(x) => m_factor = x,
                None if ty == 1 => {}
                None => notes.push(format!(
                    "moment channel units '{u}' unknown; N·{} assumed",
                    units.name()
                )),
            }
        }
        let wrenches = |factor: f64| plate_wrenches(ty, &ch, &analog, cal_m.as_ref(), &g.origin, k, factor, n_samples);
        let mut fm = wrenches(m_factor);
        // Moment-unit check: the COP must lie on the plate.
        if ty != 1
            && let Some(alt) = moment_rescale(&fm, g.half)
        {
            let ok1 = cop_on_plate(&fm, 1.0, g.half);
            notes.push(format!(
                "moment channels labelled '{}' put the COP off the plate in {}% of loaded samples; read as {}",
                analog_units[ch[3]],
                100 - 100 * ok1.0 / ok1.1,
                if alt < 1.0 { "N·mm" } else { "N·m" }
            ));
            // Rescale moments; the origin transport term is recomputed.
            fm = wrenches(m_factor * alt);
        }
        if zero_baseline {
            remove_zero_baseline(&mut fm, &params.zero, f.analog_per_frame, &mut notes);
        }
        let (force, moment): (Vec<Vec3>, Vec<Vec3>) = fm
            .iter()
            .map(|(fv, mv)| (g.rot * Vec3::from(*fv), g.rot * Vec3::from(*mv)))
            .unzip();
        plates.push(ForcePlate {
            name,
            rate_hz: f.analog_rate(),
            start_time_s: 0.0,
            foot: None,
            corners: Some(g.corners),
            origin: g.centre,
            force,
            moment,
            plate_type: ty as u8,
            notes,
        });
    }
    Ok(plates)
}

/// (samples with the COP on the plate, loaded samples) with the moments scaled by `s`.
fn cop_on_plate(fm: &[([f64; 3], [f64; 3])], s: f64, (half_x, half_y): (f64, f64)) -> (usize, usize) {
    let mut n = 0;
    let mut ok = 0;
    for (fv, mv) in fm {
        if fv[2].abs() > 50.0 {
            n += 1;
            let x = -mv[1] * s / fv[2];
            let y = mv[0] * s / fv[2];
            if x.abs() <= 1.25 * half_x && y.abs() <= 1.25 * half_y {
                ok += 1;
            }
        }
    }
    (ok, n)
}

/// A factor (1e-3 or 1e3) on the moments that puts the COP on the plate when their labelled
/// unit puts it off in most loaded samples; None when the labels are right.
fn moment_rescale(fm: &[([f64; 3], [f64; 3])], half: (f64, f64)) -> Option<f64> {
    let (ok1, n) = cop_on_plate(fm, 1.0, half);
    if n > 20 && (ok1 as f64) < 0.5 * n as f64 {
        [1e-3, 1e3]
            .into_iter()
            .find(|&alt| cop_on_plate(fm, alt, half).0 as f64 > 0.9 * n as f64)
    } else {
        None
    }
}

/// Remove the baseline over FORCE_PLATFORM:ZERO's frames, only when the plate is unloaded
/// in that window.
fn remove_zero_baseline(fm: &mut [([f64; 3], [f64; 3])], zero: &[f64], per_frame: usize, notes: &mut Vec<String>) {
    if !(zero.len() >= 2 && zero[0] >= 1.0 && zero[1] >= zero[0]) {
        return;
    }
    let a = (zero[0] as usize - 1) * per_frame;
    let b = ((zero[1] as usize) * per_frame).min(fm.len());
    if b <= a {
        return;
    }
    let nwin = (b - a) as f64;
    let mut mean = ([0.0; 3], [0.0; 3]);
    for (fv, mv) in &fm[a..b] {
        for j in 0..3 {
            mean.0[j] += fv[j] / nwin;
            mean.1[j] += mv[j] / nwin;
        }
    }
    let fz = mean.0[2].abs();
    // A window whose level is where the plate rests between steps carries an offset, not a
    // load, however large.
    let vertical: Vec<f64> = fm.iter().map(|(fv, _)| fv[2]).collect();
    let offset = super::unloaded_level(&vertical).is_some_and(|level| (level - mean.0[2]).abs() <= 5.0);
    if fz >= 20.0 && !offset {
        notes.push(format!(
            "FORCE_PLATFORM:ZERO window is loaded ({fz:.0} N); baseline not removed"
        ));
        return;
    }
    for (fv, mv) in fm.iter_mut() {
        for j in 0..3 {
            fv[j] -= mean.0[j];
            mv[j] -= mean.1[j];
        }
    }
    let fmag = (mean.0[0].powi(2) + mean.0[1].powi(2) + mean.0[2].powi(2)).sqrt();
    if fmag > 1.0 {
        notes.push(format!(
            "baseline over FORCE_PLATFORM:ZERO frames {}–{} removed ({fmag:.1} N{})",
            zero[0],
            zero[1],
            if fz >= 20.0 {
                ": a constant offset, the plate's level between steps"
            } else {
                ""
            }
        ));
    }
}

/// Force (N) and moment about the surface centre (N·m), plate axes, per analog sample.
#[allow(clippy::too_many_arguments)]
fn plate_wrenches(
    ty: i64,
    ch: &[usize],
    analog: &[Vec<f64>],
    cal: Option<&[[f64; 6]; 6]>,
    origin_m: &Vec3,
    length_to_m: f64,
    moment_to_nm: f64,
    n: usize,
) -> Vec<([f64; 3], [f64; 3])> {
    (0..n)
        .map(|s| {
            let v = |j: usize| analog[ch[j]][s];
            let (fv, mut mv) = match ty {
                1 => {
                    // Fx Fy Fz, COP (x, y) relative to the surface centre, free moment Tz.
                    let fv = Vec3::new(v(0), v(1), v(2));
                    let cop = Vec3::new(v(3), v(4), 0.0) * length_to_m;
                    let m = cop.cross(&fv) + Vec3::new(0.0, 0.0, v(5) * moment_to_nm);
                    return ([fv.x, fv.y, fv.z], [m.x, m.y, m.z]);
                }
                3 => {
                    // Kistler: fx12 fx34 fy14 fy23 fz1 fz2 fz3 fz4; ORIGIN = (a, b, az0).
                    let (a, b) = (origin_m.x, origin_m.y);
                    let fv = Vec3::new(v(0) + v(1), v(2) + v(3), v(4) + v(5) + v(6) + v(7));
                    let mx = b * (v(4) + v(5) - v(6) - v(7));
                    let my = a * (-v(4) + v(5) + v(6) - v(7));
                    let mz = b * (-v(0) + v(1)) + a * (v(2) - v(3));
                    let m = Vec3::new(mx, my, mz) + fv.cross(&Vec3::new(0.0, 0.0, origin_m.z));
                    return ([fv.x, fv.y, fv.z], [m.x, m.y, m.z]);
                }
                _ => {
                    let mut raw = [v(0), v(1), v(2), v(3), v(4), v(5)];
                    if let Some(c) = cal {
                        let r = raw;
                        for (row, out) in c.iter().zip(raw.iter_mut()) {
                            *out = row.iter().zip(&r).map(|(a, b)| a * b).sum();
                        }
                    }
                    (
                        Vec3::new(raw[0], raw[1], raw[2]),
                        Vec3::new(raw[3], raw[4], raw[5]) * moment_to_nm,
                    )
                }
            };
            // Transport the moment from the sensor origin to the surface centre.
            mv += fv.cross(origin_m);
            ([fv.x, fv.y, fv.z], [mv.x, mv.y, mv.z])
        })
        .collect()
}

/// Map an event's context and label to (foot, kind).
pub(crate) fn classify_event(context: &str, label: &str) -> Option<(Side, EventKind)> {
    let text = format!("{context} {label}").to_ascii_lowercase();
    let code: String = text.chars().filter(|c| c.is_ascii_alphabetic()).collect();
    let foot = if text.contains("right") {
        Some(Side::Right)
    } else if text.contains("left") {
        Some(Side::Left)
    } else {
        match code.chars().next() {
            Some('r') => Some(Side::Right),
            Some('l') => Some(Side::Left),
            _ => None,
        }
    }?;
    let kind = if text.contains("strike")
        || text.contains("contact")
        || code.ends_with("hs")
        || code.ends_with("fs")
        || code.ends_with("ic")
    {
        EventKind::HeelStrike
    } else if text.contains("off") || code.ends_with("to") || code.ends_with("fo") {
        EventKind::ToeOff
    } else {
        return None;
    };
    Some((foot, kind))
}

fn read_events(f: &C3dFile, warnings: &mut Vec<String>) -> Vec<Event> {
    let offset = (f.first_frame as f64 - 1.0) / f.frame_rate;
    let mut raw: Vec<(String, String, f64)> = Vec::new();
    if let Some(times) = f.param("EVENT", "TIMES") {
        let t = times.numbers();
        let n = f
            .param("EVENT", "USED")
            .and_then(Param::scalar)
            .map(|u| u as usize)
            .unwrap_or(t.len() / 2)
            .min(t.len() / 2);
        let labels = f.param("EVENT", "LABELS").map(Param::strings).unwrap_or_default();
        let contexts = f.param("EVENT", "CONTEXTS").map(Param::strings).unwrap_or_default();
        if times.dims.len() == 1 && n > 0 {
            warnings.push(format!(
                "EVENT:TIMES stored with dims [{}] instead of [2, {n}]; read as (minutes, seconds) pairs",
                times.dims[0]
            ));
        }
        for i in 0..n {
            // (minutes, seconds) pairs, first index fastest: [2, n] and [2n] have the same layout.
            let time = t[2 * i] * 60.0 + t[2 * i + 1];
            raw.push((
                contexts.get(i).cloned().unwrap_or_default(),
                labels.get(i).cloned().unwrap_or_default(),
                time,
            ));
        }
    } else {
        for (t, l) in &f.header_events {
            raw.push((String::new(), l.clone(), *t as f64));
        }
    }
    let mut events = Vec::new();
    let mut other = Vec::new();
    for (context, label, t) in raw {
        match classify_event(&context, &label) {
            Some((foot, kind)) => events.push(Event {
                foot,
                kind,
                time_s: t - offset,
                source: EventSource::File,
                label: Some(format!("{context} {label}").trim().to_string()),
            }),
            None => other.push(format!("'{} {}'", context, label).replace("' ", "'").replace(" '", "'")),
        }
    }
    if !other.is_empty() {
        warnings.push(format!(
            "{} stored event(s) are not gait events and were skipped: {}",
            other.len(),
            other.join(", ")
        ));
    }
    events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    events
}

/// What a minimal C3D writer needs to know (used by tests and fixtures).
#[derive(Debug, Clone, Default)]
pub struct C3dWriteSpec {
    pub frame_rate: f32,
    pub first_frame: u16,
    pub point_labels: Vec<String>,
    /// [point][frame] (x, y, z) in mm; NaN → written as invalid (residual −1).
    pub points: Vec<Vec<[f32; 3]>>,
    pub analog_per_frame: usize,
    pub analog_labels: Vec<String>,
    pub analog_units: Vec<String>,
    /// [channel][sample], physical values (SCALE 1, OFFSET 0).
    pub analog: Vec<Vec<f32>>,
    /// Extra parameters: (group, name, param).
    pub extra: Vec<(String, String, Param)>,
}

/// The parameter section (Intel), padded to whole 512-byte blocks.
fn param_section(params: &[(String, String, Param)]) -> Vec<u8> {
    let mut groups: Vec<String> = Vec::new();
    for (g, _, _) in params {
        if !groups.contains(g) {
            groups.push(g.clone());
        }
    }
    let mut ps: Vec<u8> = vec![1, 0x50, 0, 84];
    for (gi, g) in groups.iter().enumerate() {
        let id = -((gi + 1) as i8);
        ps.push(g.len() as u8);
        ps.push(id as u8);
        ps.extend(g.as_bytes());
        ps.extend(3i16.to_le_bytes());
        ps.push(0);
    }
    for (g, n, p) in params {
        // Every parameter's group was collected into `groups` above.
        let gid = (groups.iter().position(|x| x == g).unwrap_or(0) + 1) as i8;
        ps.push(n.len() as u8);
        ps.push(gid as u8);
        ps.extend(n.as_bytes());
        let (t, bytes): (i8, Vec<u8>) = match &p.data {
            ParamData::Char(c) => (-1, c.clone()),
            ParamData::Byte(b) => (1, b.clone()),
            ParamData::Int(v) => (2, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
            ParamData::Float(v) => (4, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        };
        let body_len = 2 + 1 + 1 + p.dims.len() + bytes.len() + 1;
        ps.extend((body_len as i16).to_le_bytes());
        ps.push(t as u8);
        ps.push(p.dims.len() as u8);
        ps.extend(p.dims.iter().map(|&d| d as u8));
        ps.extend(bytes);
        ps.push(0);
    }
    ps.extend([0, 0]);
    let p_blocks = ps.len().div_ceil(512);
    ps.resize(p_blocks * 512, 0);
    ps[2] = p_blocks as u8;
    ps
}

/// Write a floating-point Intel C3D file with the given content.
pub fn write_minimal(spec: &C3dWriteSpec) -> Vec<u8> {
    let n_points = spec.points.len();
    let frames = spec.points.first().map(|p| p.len()).unwrap_or_else(|| {
        spec.analog
            .first()
            .map_or(0, |a| a.len() / spec.analog_per_frame.max(1))
    });
    let n_analog = spec.analog.len();
    let first = spec.first_frame.max(1);
    let mut params = minimal_params(spec, frames, first);
    // POINT:DATA_START: the data block, known once the parameter section is laid out (its
    // own value does not change the section's size).
    params.push(("POINT".into(), "DATA_START".into(), int(0)));
    let p_blocks = param_section(&params).len() / 512;
    if let Some((_, _, p)) = params.last_mut() {
        p.data = ParamData::Int(vec![(2 + p_blocks) as i16]);
    }
    let ps = param_section(&params);
    let data_block = 2 + p_blocks;
    let mut h = vec![0u8; 512];
    h[0] = 2;
    h[1] = 0x50;
    h[2..4].copy_from_slice(&(n_points as u16).to_le_bytes());
    h[4..6].copy_from_slice(&((n_analog * spec.analog_per_frame) as u16).to_le_bytes());
    h[6..8].copy_from_slice(&first.to_le_bytes());
    // A last frame beyond the header's 16 bits is in TRIAL:ACTUAL_END_FIELD (C3D manual):
    // the header holds the largest it can.
    let last = (first as usize + frames).saturating_sub(1);
    h[8..10].copy_from_slice(&(last.min(u16::MAX as usize) as u16).to_le_bytes());
    h[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
    h[16..18].copy_from_slice(&(data_block as u16).to_le_bytes());
    h[18..20].copy_from_slice(&(spec.analog_per_frame as u16).to_le_bytes());
    h[20..24].copy_from_slice(&spec.frame_rate.to_le_bytes());
    let mut out = h;
    out.extend(ps);
    out.reserve(frames * 4 * (4 * n_points + n_analog * spec.analog_per_frame));
    for fr in 0..frames {
        for p in &spec.points {
            let v = p[fr];
            let word = if v.iter().any(|x| !x.is_finite()) {
                [0.0f32, 0.0, 0.0, -1.0]
            } else {
                [v[0], v[1], v[2], 0.0]
            };
            for x in word {
                out.extend(x.to_le_bytes());
            }
        }
        for s in 0..spec.analog_per_frame {
            for a in &spec.analog {
                out.extend(a[fr * spec.analog_per_frame + s].to_le_bytes());
            }
        }
    }
    let blocks = out.len().div_ceil(512);
    out.resize(blocks * 512, 0);
    out
}

fn int(v: i16) -> Param {
    Param {
        dims: vec![],
        data: ParamData::Int(vec![v]),
    }
}

fn float(v: f32) -> Param {
    Param {
        dims: vec![],
        data: ParamData::Float(vec![v]),
    }
}

/// The POINT, ANALOG (and, for long trials, TRIAL) parameters of a minimal file, then the
/// spec's own.
fn minimal_params(spec: &C3dWriteSpec, frames: usize, first: u16) -> Vec<(String, String, Param)> {
    let (n_points, n_analog) = (spec.points.len(), spec.analog.len());
    let chars = Param::strings_of;
    let mut params: Vec<(String, String, Param)> = Vec::new();
    let mut push = |g: &str, n: &str, v: Param| params.push((g.into(), n.into(), v));
    push("POINT", "USED", int(n_points as i16));
    push("POINT", "SCALE", float(-1.0));
    push("POINT", "RATE", float(spec.frame_rate));
    // POINT:FRAMES is read unsigned (0–65535); beyond, TRIAL:ACTUAL_*_FIELD hold the frames.
    push("POINT", "FRAMES", int(frames.min(u16::MAX as usize) as u16 as i16));
    if frames > i16::MAX as usize {
        let field = |v: usize| Param {
            dims: vec![2],
            data: ParamData::Int(vec![(v & 0xffff) as u16 as i16, (v >> 16) as u16 as i16]),
        };
        push("TRIAL", "ACTUAL_START_FIELD", field(first as usize));
        push("TRIAL", "ACTUAL_END_FIELD", field(first as usize + frames - 1));
    }
    push(
        "POINT",
        "UNITS",
        Param {
            dims: vec![2],
            data: ParamData::Char(b"mm".to_vec()),
        },
    );
    push("POINT", "LABELS", chars(&spec.point_labels));
    push("ANALOG", "USED", int(n_analog as i16));
    if n_analog > 0 {
        push("ANALOG", "LABELS", chars(&spec.analog_labels));
        push("ANALOG", "UNITS", chars(&spec.analog_units));
        push(
            "ANALOG",
            "SCALE",
            Param {
                dims: vec![n_analog],
                data: ParamData::Float(vec![1.0; n_analog]),
            },
        );
        push(
            "ANALOG",
            "OFFSET",
            Param {
                dims: vec![n_analog],
                data: ParamData::Int(vec![0; n_analog]),
            },
        );
        push("ANALOG", "GEN_SCALE", float(1.0));
        push("ANALOG", "RATE", float(spec.frame_rate * spec.analog_per_frame as f32));
    }
    params.extend(spec.extra.iter().cloned());
    params
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_labels_are_classified() {
        assert_eq!(
            classify_event("Right", "Foot Strike"),
            Some((Side::Right, EventKind::HeelStrike))
        );
        assert_eq!(
            classify_event("Left", "Foot Off"),
            Some((Side::Left, EventKind::ToeOff))
        );
        assert_eq!(classify_event("LHS", ""), Some((Side::Left, EventKind::HeelStrike)));
        assert_eq!(classify_event("RTO", ""), Some((Side::Right, EventKind::ToeOff)));
        assert_eq!(classify_event("General", "Left-FP"), None);
    }

    #[test]
    fn dec_floats_decode() {
        // 1.0 in VAX F-float is 0x4080 0x0000 word-swapped: bytes 80 40 00 00.
        assert_eq!(decode_f32(Processor::Dec, [0x80, 0x40, 0x00, 0x00]), 1.0);
        assert_eq!(decode_f32(Processor::Mips, 1.5f32.to_be_bytes()), 1.5);
    }
}
