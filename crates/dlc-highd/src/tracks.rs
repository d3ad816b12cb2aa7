//! `NN_tracks.csv`: a streaming, parallel reader that validates every row against tracksMeta and the lane
//! layout, adds the road-frame columns and writes Parquet parts.
//!
//! The file body is cut into one contiguous byte range per worker (at line boundaries); each worker reads its
//! range in fixed-size blocks and writes its own part file, so the parts in range order hold the rows in file
//! order, memory stays bounded by the block size whatever the file size, and both cores are busy.
//! Frame contiguity and duplicates are checked with one bit per (track, frame) of tracksMeta's frame span, set
//! atomically by the workers, so rows need not be grouped or sorted.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use arrow::array::{ArrayRef, BooleanArray, Float64Array, Int32Array};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use arrow::record_batch::RecordBatch;
use dlc_store::PartWriter;

use crate::columns::{
    ACCELERATION_LANE, LANE_FROM_RIGHT, RECORDING_ID, ROAD_FRAME, TRACKS, TRACKS_FLOAT, TRACKS_INT,
    TRACKS_NEIGHBOURS,
};
use crate::error::{HighdError, Issue, IssueKind, Result, io};
use crate::fields::{FieldAt, header_index, parse_f64, parse_i32, split_fields, trim_cr};
use crate::lanes::LaneLayout;
use crate::meta::TrackMeta;
use crate::road::{ImageRow, frame_time, to_road_frame};

/// Bytes read per block by a worker.
const BLOCK: usize = 8 << 20;
/// Rows per Arrow batch handed to the Parquet writer.
const BATCH_ROWS: usize = 65_536;
/// Ranges are not cut smaller than this.
const MIN_RANGE: u64 = 4 << 20;

/// Schema of the `tracks` store: `recording_id`, the 25 raw columns, the road frame, lane facts.
pub fn tracks_schema() -> SchemaRef {
    let mut fields = vec![Field::new(RECORDING_ID, DataType::Int32, false)];
    for (i, name) in TRACKS.iter().enumerate() {
        let ty = if TRACKS_INT.contains(&i) { DataType::Int32 } else { DataType::Float64 };
        fields.push(Field::new(*name, ty, false));
    }
    for name in ROAD_FRAME {
        fields.push(Field::new(name, DataType::Float64, false));
    }
    fields.push(Field::new(LANE_FROM_RIGHT, DataType::Int32, true));
    fields.push(Field::new(ACCELERATION_LANE, DataType::Boolean, false));
    Arc::new(Schema::new(fields))
}

/// Looks up a track's position in tracksMeta by id.
#[derive(Debug, Clone)]
pub struct TrackIndex {
    dense: Vec<u32>,
    sorted: Vec<(i32, u32)>,
}

impl TrackIndex {
    /// Builds the index (dense when ids are compact, as in highD).
    pub fn new(metas: &[TrackMeta]) -> TrackIndex {
        Self::from_ids(&metas.iter().map(|m| m.id).collect::<Vec<_>>())
    }

    /// Builds the index over `ids` (position i holds `ids[i]`); negative or sparse ids use a sorted table.
    pub fn from_ids(ids: &[i32]) -> TrackIndex {
        let max = ids.iter().copied().max().unwrap_or(0);
        let min = ids.iter().copied().min().unwrap_or(0);
        if min >= 0 && (max as usize) <= ids.len() * 4 + 1024 {
            let mut dense = vec![u32::MAX; max as usize + 1];
            for (i, &id) in ids.iter().enumerate() {
                dense[id as usize] = i as u32;
            }
            TrackIndex { dense, sorted: Vec::new() }
        } else {
            let mut sorted: Vec<(i32, u32)> = ids.iter().enumerate().map(|(i, &id)| (id, i as u32)).collect();
            sorted.sort_unstable();
            TrackIndex { dense: Vec::new(), sorted }
        }
    }

    /// Position of `id` in tracksMeta.
    #[inline]
    pub fn get(&self, id: i32) -> Option<usize> {
        if !self.dense.is_empty() {
            let i = *self.dense.get(usize::try_from(id).ok()?)?;
            (i != u32::MAX).then_some(i as usize)
        } else {
            self.sorted.binary_search_by_key(&id, |e| e.0).ok().map(|k| self.sorted[k].1 as usize)
        }
    }
}

/// Shared, read-only context of one recording's tracks file.
pub struct TracksJob<'a> {
    /// The tracks file.
    pub path: &'a Path,
    /// Recording id.
    pub recording: u32,
    /// tracksMeta rows.
    pub metas: &'a [TrackMeta],
    /// Lane layout.
    pub layout: &'a LaneLayout,
    /// Frames per second.
    pub frame_rate: f64,
    /// Downgrade consistency issues to warnings.
    pub lenient: bool,
    /// Parquet zstd level.
    pub zstd_level: i32,
    /// Set by any failing worker to stop the others.
    pub abort: &'a AtomicBool,
    /// Called with the number of bytes consumed after each block.
    pub on_bytes: &'a (dyn Fn(u64) + Sync),
}

/// A run of consecutive rows of one track inside one range, for the laneId-switch count.
#[derive(Debug, Clone)]
struct Segment {
    track: usize,
    first_frame: i32,
    first_lane: i32,
    last_frame: i32,
    last_lane: i32,
    switches: i32,
    rows: u64,
    ordered: bool,
}

/// What one range produced.
struct RangeOutput {
    part: Option<(PathBuf, u64)>,
    segments: Vec<Segment>,
    lines: u64,
    issues: IssueSink,
}

/// Counts issues by kind and keeps the first few as examples.
#[derive(Debug, Default, Clone)]
pub struct IssueSink {
    /// Count per kind.
    pub counts: std::collections::BTreeMap<IssueKind, u64>,
    /// The first issues (at most [`IssueSink::EXAMPLES`]).
    pub examples: Vec<Issue>,
}

impl IssueSink {
    /// Examples kept.
    pub const EXAMPLES: usize = 20;

    /// Records an issue: an error in strict mode, a counted warning in lenient mode.
    pub fn push(&mut self, issue: Issue, lenient: bool) -> Result<()> {
        if !lenient {
            return Err(HighdError::Inconsistent(Box::new(issue)));
        }
        *self.counts.entry(issue.kind).or_default() += 1;
        if self.examples.len() < Self::EXAMPLES {
            self.examples.push(issue);
        }
        Ok(())
    }

    /// Adds another sink's counts and examples; `line_base` is added to the other's line numbers.
    pub fn merge(&mut self, other: IssueSink, line_base: u64) {
        for (k, v) in other.counts {
            *self.counts.entry(k).or_default() += v;
        }
        for mut e in other.examples {
            if self.examples.len() >= Self::EXAMPLES {
                break;
            }
            e.line = e.line.map(|l| l + line_base);
            self.examples.push(e);
        }
    }

    /// Total issues.
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }
}

/// Result of reading one tracks file.
pub struct TracksOutput {
    /// Part files in row order (under the store's tmp folder) and their row counts.
    pub parts: Vec<(PathBuf, u64)>,
    /// Rows written.
    pub rows: u64,
    /// Warnings (lenient mode).
    pub issues: IssueSink,
}

/// Reads, validates and converts a tracks file into Parquet parts under the tmp folder of the store at
/// `store_root`.
pub fn read_tracks(job: &TracksJob<'_>, store_root: &Path) -> Result<TracksOutput> {
    use rayon::prelude::*;
    let mut f = File::open(job.path).map_err(io("open", job.path))?;
    let len = f.metadata().map_err(io("stat", job.path))?.len();
    let mut head = Vec::new();
    (&mut f).take(1 << 16).read_to_end(&mut head).map_err(io("read", job.path))?;
    let Some(nl) = memchr::memchr(b'\n', &head) else {
        if head.is_empty() {
            return Err(HighdError::Format {
                file: job.path.into(),
                message: "file is empty (expected a header row)".into(),
            });
        }
        return Err(HighdError::Format {
            file: job.path.into(),
            message: "no newline after the header row".into(),
        });
    };
    let (col_idx, width) = header_index(job.path, &head[..nl], &TRACKS)?;
    let body_start = nl as u64 + 1;
    (job.on_bytes)(body_start);
    let workers = rayon::current_num_threads().max(1) as u64;
    let n_ranges = ((len - body_start) / MIN_RANGE).clamp(1, workers);
    let ranges = split_ranges(job.path, body_start, len, n_ranges)?;

    let index = TrackIndex::new(job.metas);
    let mut bit_offset = Vec::with_capacity(job.metas.len() + 1);
    let mut total_bits = 0u64;
    for m in job.metas {
        bit_offset.push(total_bits);
        total_bits += span(m);
    }
    let bits: Vec<AtomicU64> = (0..total_bits.div_ceil(64)).map(|_| AtomicU64::new(0)).collect();
    let shared = Shared { job, index: &index, bit_offset: &bit_offset, bits: &bits, col_idx, width };

    let results: Vec<std::result::Result<RangeOutput, HighdError>> = ranges
        .par_iter()
        .map(|&(start, end)| {
            let r = process_range(&shared, store_root, start, end);
            if r.is_err() {
                job.abort.store(true, Ordering::Relaxed);
            }
            r
        })
        .collect();
    // Report the first real error (not the cancellations it caused), with its line made absolute.
    let mut outputs = Vec::with_capacity(results.len());
    let mut first_err: Option<(usize, HighdError)> = None;
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(o) => outputs.push(o),
            Err(HighdError::Cancelled) => {
                if first_err.is_none() {
                    first_err = Some((i, HighdError::Cancelled));
                }
            }
            Err(e) => {
                if first_err.as_ref().is_none_or(|(_, f)| matches!(f, HighdError::Cancelled)) {
                    first_err = Some((i, e));
                }
            }
        }
    }
    if let Some((i, e)) = first_err {
        let base = count_lines_before(job.path, ranges[i].0)?;
        return Err(shift_line(e, base));
    }

    let mut issues = IssueSink::default();
    let mut line_base = 1u64; // the header
    let mut parts = Vec::new();
    let mut rows = 0;
    let mut segments = Vec::new();
    for o in outputs {
        issues.merge(o.issues, line_base);
        line_base += o.lines;
        if let Some((p, n)) = o.part {
            rows += n;
            parts.push((p, n));
        }
        segments.extend(o.segments);
    }
    check_tracks(&shared, &segments, &mut issues)?;
    Ok(TracksOutput { parts, rows, issues })
}

fn span(m: &TrackMeta) -> u64 {
    (m.final_frame as i64 - m.initial_frame as i64 + 1).max(0) as u64
}

struct Shared<'a> {
    job: &'a TracksJob<'a>,
    index: &'a TrackIndex,
    bit_offset: &'a [u64],
    bits: &'a [AtomicU64],
    col_idx: [usize; 25],
    width: usize,
}

/// Cuts `[body_start, len)` into `n` ranges that start at line starts.
fn split_ranges(path: &Path, body_start: u64, len: u64, n: u64) -> Result<Vec<(u64, u64)>> {
    let mut cuts = vec![body_start];
    let mut f = File::open(path).map_err(io("open", path))?;
    let mut buf = vec![0u8; 1 << 16];
    for k in 1..n {
        let target = body_start + (len - body_start) * k / n;
        let prev = *cuts.last().unwrap_or(&body_start);
        if target <= prev {
            continue;
        }
        f.seek(SeekFrom::Start(target - 1)).map_err(io("seek", path))?;
        let mut pos = target - 1;
        let cut = loop {
            let got = f.read(&mut buf).map_err(io("read", path))?;
            if got == 0 {
                break len;
            }
            if let Some(i) = memchr::memchr(b'\n', &buf[..got]) {
                break pos + i as u64 + 1;
            }
            pos += got as u64;
        };
        if cut < len && cut > prev {
            cuts.push(cut);
        }
    }
    cuts.push(len);
    Ok(cuts.windows(2).map(|w| (w[0], w[1])).collect())
}

fn count_lines_before(path: &Path, offset: u64) -> Result<u64> {
    let mut f = File::open(path).map_err(io("open", path))?.take(offset);
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let got = f.read(&mut buf).map_err(io("read", path))?;
        if got == 0 {
            return Ok(n);
        }
        n += memchr::memchr_iter(b'\n', &buf[..got]).count() as u64;
    }
}

fn shift_line(e: HighdError, base: u64) -> HighdError {
    match e {
        HighdError::Parse { file, line, column, name, expected, found } => {
            HighdError::Parse { file, line: line + base, column, name, expected, found }
        }
        HighdError::FieldCount { file, line, expected, found } => {
            HighdError::FieldCount { file, line: line + base, expected, found }
        }
        HighdError::Inconsistent(mut issue) => {
            issue.line = issue.line.map(|l| l + base);
            HighdError::Inconsistent(issue)
        }
        other => other,
    }
}

/// Column buffers of one batch.
#[derive(Default)]
struct Columns {
    ints: [Vec<i32>; 11],
    floats: [Vec<f64>; 14],
    road: [Vec<f64>; 7],
    lane_from_right: Vec<Option<i32>>,
    accel: Vec<bool>,
}

impl Columns {
    fn len(&self) -> usize {
        self.accel.len()
    }

    fn take_batch(&mut self, recording: i32, schema: &SchemaRef) -> Result<RecordBatch> {
        let n = self.len();
        let mut cols: Vec<ArrayRef> = Vec::with_capacity(36);
        cols.push(Arc::new(Int32Array::from(vec![recording; n])));
        let (mut ii, mut fi) = (0, 0);
        for i in 0..TRACKS.len() {
            if TRACKS_INT.contains(&i) {
                cols.push(Arc::new(Int32Array::from(std::mem::take(&mut self.ints[ii]))));
                ii += 1;
            } else {
                cols.push(Arc::new(Float64Array::from(std::mem::take(&mut self.floats[fi]))));
                fi += 1;
            }
        }
        for r in &mut self.road {
            cols.push(Arc::new(Float64Array::from(std::mem::take(r))));
        }
        cols.push(Arc::new(Int32Array::from(std::mem::take(&mut self.lane_from_right))));
        cols.push(Arc::new(BooleanArray::from(std::mem::take(&mut self.accel))));
        Ok(RecordBatch::try_new(Arc::clone(schema), cols)?)
    }
}

/// Position of each tracks column in the int/float buffers.
const fn slot_of(i: usize) -> (bool, usize) {
    let mut k = 0;
    while k < TRACKS_INT.len() {
        if TRACKS_INT[k] == i {
            return (true, k);
        }
        k += 1;
    }
    let mut k = 0;
    while k < TRACKS_FLOAT.len() {
        if TRACKS_FLOAT[k] == i {
            return (false, k);
        }
        k += 1;
    }
    (false, usize::MAX)
}

fn process_range(sh: &Shared<'_>, store: &Path, start: u64, end: u64) -> Result<RangeOutput> {
    let job = sh.job;
    let path = job.path;
    let mut f = File::open(path).map_err(io("open", path))?;
    f.seek(SeekFrom::Start(start)).map_err(io("seek", path))?;
    let mut reader = f.take(end - start);
    let schema = tracks_schema();
    let mut out = RangeOutput { part: None, segments: Vec::new(), lines: 0, issues: IssueSink::default() };
    let mut writer: Option<PartWriter> = None;
    let mut cols = Columns::default();
    let mut buf = vec![0u8; BLOCK];
    let mut filled = 0usize;
    let mut fields = Vec::with_capacity(32);
    let mut seg: Option<Segment> = None;
    loop {
        if job.abort.load(Ordering::Relaxed) {
            return Err(HighdError::Cancelled);
        }
        if filled == buf.len() {
            buf.resize(buf.len() * 2, 0);
        }
        let got = reader.read(&mut buf[filled..]).map_err(io("read", path))?;
        filled += got;
        let eof = got == 0;
        let upto = if eof {
            filled
        } else {
            match memchr::memrchr(b'\n', &buf[..filled]) {
                Some(i) => i + 1,
                None => continue,
            }
        };
        let chunk = &buf[..upto];
        let mut s = 0usize;
        while s < chunk.len() {
            let e = memchr::memchr(b'\n', &chunk[s..]).map_or(chunk.len(), |i| s + i);
            let line = trim_cr(&chunk[s..e]);
            out.lines += 1;
            s = e + 1;
            if line.is_empty() {
                continue;
            }
            parse_row(sh, line, out.lines, &mut fields, &mut cols, &mut seg, &mut out)?;
            if cols.len() >= BATCH_ROWS {
                flush(&mut cols, &mut writer, store, job, &schema)?;
            }
        }
        (job.on_bytes)(upto as u64);
        buf.copy_within(upto..filled, 0);
        filled -= upto;
        if eof {
            break;
        }
    }
    if cols.len() > 0 {
        flush(&mut cols, &mut writer, store, job, &schema)?;
    }
    if let Some(s) = seg.take() {
        out.segments.push(s);
    }
    out.part = writer.map(PartWriter::finish).transpose()?;
    Ok(out)
}

fn flush(
    cols: &mut Columns,
    writer: &mut Option<PartWriter>,
    store: &Path,
    job: &TracksJob<'_>,
    schema: &SchemaRef,
) -> Result<()> {
    let batch = cols.take_batch(job.recording as i32, schema)?;
    if writer.is_none() {
        let props = dlc_store::writer_properties(job.zstd_level);
        *writer = Some(PartWriter::create(dlc_store::tmp_file(store, "tracks"), Arc::clone(schema), props)?);
    }
    if let Some(w) = writer.as_mut() {
        w.write(&batch)?;
    }
    Ok(())
}

#[inline]
fn parse_row(
    sh: &Shared<'_>,
    line: &[u8],
    line_no: u64,
    fields: &mut Vec<(u32, u32)>,
    cols: &mut Columns,
    seg: &mut Option<Segment>,
    out: &mut RangeOutput,
) -> Result<()> {
    let job = sh.job;
    split_fields(line, fields);
    if fields.len() != sh.width {
        return Err(HighdError::FieldCount {
            file: job.path.into(),
            line: line_no,
            expected: sh.width,
            found: fields.len(),
        });
    }
    let mut ints = [0i32; 11];
    let mut floats = [0f64; 14];
    for (i, name) in TRACKS.iter().enumerate() {
        let c = sh.col_idx[i];
        let (a, b) = fields[c];
        let v = &line[a as usize..b as usize];
        let at = FieldAt { file: job.path, line: line_no, column: c, name };
        match slot_of(i) {
            (true, k) => ints[k] = parse_i32(v, at)?,
            (false, k) => floats[k] = parse_f64(v, at)?,
        }
    }
    let frame = ints[0];
    let id = ints[1];
    let lane = ints[10];
    let issue = |kind, col: usize, message: String| Issue {
        kind,
        file: job.path.into(),
        line: Some(line_no),
        column: Some((sh.col_idx[col] + 1, TRACKS[col].to_string())),
        recording: job.recording,
        track: Some(id as i64),
        frame: Some(frame as i64),
        message,
    };
    let Some(t) = sh.index.get(id) else {
        // Without tracksMeta the row has no driving direction: it is dropped (counted) in lenient mode.
        return out.issues.push(
            issue(IssueKind::UnknownTrack, 1, format!("track id {id} is not listed in tracksMeta")),
            job.lenient,
        );
    };
    let m = &job.metas[t];
    let off = frame as i64 - m.initial_frame as i64;
    if off < 0 || off as u64 >= span(m) {
        out.issues.push(
            issue(
                IssueKind::NonContiguousFrames,
                0,
                format!(
                    "expected a frame in initialFrame..finalFrame = {}..{}, found {frame}",
                    m.initial_frame, m.final_frame
                ),
            ),
            job.lenient,
        )?;
    } else {
        let bit = sh.bit_offset[t] + off as u64;
        let prev = sh.bits[(bit / 64) as usize].fetch_or(1 << (bit % 64), Ordering::Relaxed);
        if prev & (1 << (bit % 64)) != 0 {
            out.issues.push(
                issue(IssueKind::NonContiguousFrames, 0, format!("frame {frame} of track {id} occurs twice")),
                job.lenient,
            )?;
        }
    }
    for &c in &TRACKS_NEIGHBOURS {
        let (_, k) = slot_of(c);
        let n = ints[k];
        if n == 0 {
            continue;
        }
        let present = sh
            .index
            .get(n)
            .map(|j| &job.metas[j])
            .filter(|o| o.initial_frame <= frame && frame <= o.final_frame);
        if present.is_none() {
            let why = match sh.index.get(n) {
                None => "is not listed in tracksMeta".to_string(),
                Some(j) => format!(
                    "is not present in this frame (its frames are {}..{})",
                    job.metas[j].initial_frame, job.metas[j].final_frame
                ),
            };
            out.issues.push(
                issue(
                    IssueKind::NeighbourAbsent,
                    c,
                    format!("expected the id of a track present in frame {frame}, found {n}, which {why}"),
                ),
                job.lenient,
            )?;
        }
    }
    let dir = m.driving_direction;
    let lane_from_right = job.layout.lane_from_right(dir, lane);
    if lane_from_right.is_none() {
        let (lo, hi) = job.layout.lane_range(dir);
        let other = if dir == 1 { 2 } else { 1 };
        let kind = if job.layout.contains(other, lane) {
            IssueKind::DirectionMismatch
        } else {
            IssueKind::LaneOutOfRange
        };
        out.issues.push(
            issue(
                kind,
                24,
                format!("expected a laneId in {lo}..{hi} (driving direction {dir}), found {lane}"),
            ),
            job.lenient,
        )?;
    }
    let img = ImageRow {
        x: floats[0],
        y: floats[1],
        width: floats[2],
        height: floats[3],
        vx: floats[4],
        vy: floats[5],
        ax: floats[6],
        ay: floats[7],
    };
    let r = to_road_frame(dir, &img);
    for (k, v) in ints.iter().enumerate() {
        cols.ints[k].push(*v);
    }
    for (k, v) in floats.iter().enumerate() {
        cols.floats[k].push(*v);
    }
    let road = [frame_time(frame as i64, job.frame_rate), r.s, r.l, r.v_lon, r.v_lat, r.a_lon, r.a_lat];
    for (k, v) in road.iter().enumerate() {
        cols.road[k].push(*v);
    }
    cols.lane_from_right.push(lane_from_right);
    cols.accel.push(job.layout.is_acceleration_lane(lane));

    match seg {
        Some(s) if s.track == t => {
            if frame == s.last_frame + 1 {
                if lane != s.last_lane {
                    s.switches += 1;
                }
            } else {
                s.ordered = false;
            }
            s.last_frame = frame;
            s.last_lane = lane;
            s.rows += 1;
        }
        _ => {
            if let Some(s) = seg.take() {
                out.segments.push(s);
            }
            *seg = Some(Segment {
                track: t,
                first_frame: frame,
                first_lane: lane,
                last_frame: frame,
                last_lane: lane,
                switches: 0,
                rows: 1,
                ordered: true,
            });
        }
    }
    Ok(())
}

/// Track-level checks once every row is read: row counts, missing frames, numLaneChanges.
fn check_tracks(sh: &Shared<'_>, segments: &[Segment], issues: &mut IssueSink) -> Result<()> {
    let job = sh.job;
    let n = job.metas.len();
    let mut rows = vec![0u64; n];
    // Lane-change count per track, None once its rows are not one ordered chain.
    let mut chain: Vec<Option<(i32, i32, i32)>> = vec![None; n]; // (last_frame, last_lane, switches)
    let mut broken = vec![false; n];
    for s in segments {
        rows[s.track] += s.rows;
        if !s.ordered {
            broken[s.track] = true;
        }
        match chain[s.track] {
            None if !broken[s.track] => chain[s.track] = Some((s.last_frame, s.last_lane, s.switches)),
            Some((lf, ll, sw)) if s.first_frame == lf + 1 => {
                let boundary = i32::from(s.first_lane != ll);
                chain[s.track] = Some((s.last_frame, s.last_lane, sw + boundary + s.switches));
            }
            _ => broken[s.track] = true,
        }
    }
    for (t, m) in job.metas.iter().enumerate() {
        let issue = |kind, message: String| Issue {
            kind,
            file: job.path.into(),
            line: None,
            column: None,
            recording: job.recording,
            track: Some(m.id as i64),
            frame: None,
            message,
        };
        if rows[t] != m.num_frames.max(0) as u64 {
            issues.push(
                issue(
                    IssueKind::RowCount,
                    format!("expected numFrames = {} rows (tracksMeta), found {}", m.num_frames, rows[t]),
                ),
                job.lenient,
            )?;
        }
        let total = span(m);
        let base = sh.bit_offset[t];
        if let Some(missing) = (0..total).find(|k| {
            let bit = base + k;
            sh.bits[(bit / 64) as usize].load(Ordering::Relaxed) & (1 << (bit % 64)) == 0
        }) {
            issues.push(
                issue(
                    IssueKind::NonContiguousFrames,
                    format!(
                        "expected every frame of {}..{}, frame {} is missing",
                        m.initial_frame,
                        m.final_frame,
                        m.initial_frame as i64 + missing as i64
                    ),
                ),
                job.lenient,
            )?;
        }
        if let (false, Some((_, _, switches))) = (broken[t], chain[t])
            && switches != m.num_lane_changes
        {
            issues.push(
                issue(
                    IssueKind::NumLaneChanges,
                    format!("expected numLaneChanges = {} (tracksMeta), found {switches} laneId switches in the tracks file", m.num_lane_changes),
                ),
                job.lenient,
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::TrackIndex;

    #[test]
    fn index_handles_dense_sparse_and_negative_ids() {
        let dense = TrackIndex::from_ids(&[1, 2, 3, 5]);
        assert_eq!((dense.get(5), dense.get(4), dense.get(-1), dense.get(99)), (Some(3), None, None, None));
        let neg = TrackIndex::from_ids(&[-5, 7]);
        assert_eq!((neg.get(-5), neg.get(7), neg.get(0)), (Some(0), Some(1), None));
        let sparse = TrackIndex::from_ids(&[1, 1_000_000_000]);
        assert_eq!(sparse.get(1_000_000_000), Some(1));
    }
}
