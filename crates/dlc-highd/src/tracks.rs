//! `NN_tracks.csv`: a streaming, parallel reader that validates every row against tracksMeta and the lane
//! layout, adds the road-frame columns and writes Parquet parts.
//!
//! The file body is cut into one contiguous byte range per worker (at line boundaries); each worker reads its
//! range in small pieces into a fixed-size buffer and writes its own part file, so the parts in range order
//! hold the rows in file order, memory stays bounded by the buffer whatever the file size, and both cores are
//! busy. Each piece is hashed into the file's content hash ([`RangeHasher`]) and parsed while it is in the
//! core's cache: the file is read once, except that a range whose last hash block runs past its end reads
//! the rest of that block again (at most one block, 64 MiB, per range; about 35 MB of a 1 GB file on 2 cores).
//! Frame contiguity and duplicates are checked with one bit per (track, frame) of tracksMeta's frame span, set
//! atomically by the workers, so rows need not be grouped or sorted. Those spans are claims: before anything is
//! allocated for them their sum is bounded by a multiple of the rows the file can hold ([`MIN_ROW_BYTES`] per
//! row), and an impossible span is rejected at its tracksMeta line. Lines are bounded by [`MAX_LINE`]; a failed read removes
//! the part files it wrote.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::columns::TRACKS_META;

use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use dlc_store::{ColumnValues, ColumnWriter};

use crate::columns::{
    ACCELERATION_LANE, LANE_FROM_RIGHT, RECORDING_ID, ROAD_FRAME, TRACKS, TRACKS_FLOAT, TRACKS_INT,
    TRACKS_NEIGHBOURS,
};
use crate::error::{HighdError, Issue, IssueKind, Result, io};
use crate::fields::{
    FieldAt, MAX_LINE, POW10, header_index, line_too_long, parse_f64, parse_i32, split_fields, trim_cr,
};
use crate::hash::RangeHasher;
use crate::lanes::LaneLayout;
use crate::meta::TrackMeta;
use crate::road::{ImageRow, frame_time, to_road_frame};

/// A worker's read buffer: room for a piece after a partial line (lines are at most [`MAX_LINE`]).
const BUFFER: usize = MAX_LINE + 4 * READ_STEP;
/// Bytes asked for per read: each piece is hashed and parsed while it is still in the core's cache (whole
/// 8 MiB reads measured ≈ 3 % slower at 1 GB).
const READ_STEP: usize = 256 << 10;
/// Rows per row group of a tracks part (the column buffers hold one batch of them).
const BATCH_ROWS: usize = 131_072;
/// Ranges are not cut smaller than this.
const MIN_RANGE: u64 = 4 << 20;
/// The shortest possible tracks row: 25 one-character fields, 24 commas and a newline. A file of `n` body
/// bytes holds at most `n / MIN_ROW_BYTES + 1` rows.
pub const MIN_ROW_BYTES: u64 = 50;
/// Frame spans (bits of the frame bitmap) allowed beyond what the file can hold, so that a truncated file is
/// reported as missing rows rather than as impossible claims: 2 MiB of bitmap.
const SPAN_SLACK: u64 = 1 << 24;
/// Frame spans allowed per row the file can hold: the bitmap stays under a sixth of the file's size.
const SPANS_PER_ROW: u64 = 64;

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
    /// The tracksMeta file (track-level claims are reported at its lines).
    pub meta_path: &'a Path,
    /// Positions of the tracksMeta columns in its header ([`TRACKS_META`] order).
    pub meta_columns: &'a [usize; 16],
    /// Strict, or lenient with a warning ceiling.
    pub mode: Mode<'a>,
    /// Parquet zstd level.
    pub zstd_level: i32,
    /// Set by any failing worker to stop the others.
    pub abort: &'a AtomicBool,
    /// Called with the number of bytes consumed after each block.
    pub on_bytes: &'a (dyn Fn(u64) + Sync),
}

/// A run of consecutive rows of one track inside one range, for the laneId-switch count and for naming the
/// lines of track-level errors.
#[derive(Debug, Clone)]
struct Segment {
    track: usize,
    first_line: u64,
    last_line: u64,
    /// The first line whose frame skips ahead, and the frame expected there.
    gap: Option<(u64, i32)>,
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
    /// Non-empty lines (rows, whether kept or not).
    rows_seen: u64,
    issues: IssueSink,
    /// The digests of the content-hash blocks this range owns ([`RangeHasher`]).
    digests: Vec<u128>,
}

/// Strict mode (a consistency issue is an error) or lenient mode (counted warnings up to a ceiling).
#[derive(Debug, Clone, Copy)]
pub enum Mode<'a> {
    /// Every issue is an error.
    Strict,
    /// Issues are warnings until the budget is spent.
    Lenient(&'a WarningBudget),
}

/// The ceiling on one recording's warnings in lenient mode, shared by the workers.
#[derive(Debug)]
pub struct WarningBudget {
    limit: u64,
    total: AtomicU64,
    counts: [AtomicU64; IssueKind::ALL.len()],
}

impl WarningBudget {
    /// A budget of `limit` warnings.
    pub fn new(limit: u64) -> WarningBudget {
        WarningBudget { limit, total: AtomicU64::new(0), counts: Default::default() }
    }

    /// The ceiling.
    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// Counts one warning; false once the ceiling is passed.
    fn take(&self, kind: IssueKind) -> bool {
        self.counts[kind.index()].fetch_add(1, Ordering::Relaxed);
        self.total.fetch_add(1, Ordering::Relaxed) < self.limit
    }

    /// Counts by kind so far, e.g. `row_count: 3, lane_out_of_range: 9`.
    pub fn summary(&self) -> String {
        let parts: Vec<String> = IssueKind::ALL
            .iter()
            .filter_map(|k| {
                let n = self.counts[k.index()].load(Ordering::Relaxed);
                (n > 0).then(|| format!("{}: {n}", k.name()))
            })
            .collect();
        parts.join(", ")
    }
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

    /// Records an issue: an error in strict mode, a counted warning in lenient mode until the budget is spent.
    pub fn push(&mut self, issue: Issue, mode: Mode<'_>) -> Result<()> {
        let Mode::Lenient(budget) = mode else {
            return Err(HighdError::Inconsistent(Box::new(issue)));
        };
        *self.counts.entry(issue.kind).or_default() += 1;
        let within = budget.take(issue.kind);
        if !within {
            let file = issue.file.clone();
            let first = self.examples.first().cloned().unwrap_or(issue);
            return Err(HighdError::TooManyWarnings {
                file,
                recording: first.recording,
                limit: budget.limit(),
                summary: budget.summary(),
                first: Box::new(first),
            });
        }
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
    /// The file's content hash ([`crate::hash::hash_file`]'s digest), from the bytes the workers read.
    pub hash: String,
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
            message: format!("no newline in the first {} bytes (expected a header row)", head.len()),
        });
    };
    let (col_idx, width) = header_index(job.path, &head[..nl], &TRACKS)?;
    let body_start = nl as u64 + 1;
    if body_start > len {
        // The header was read past the length stat gave: the file grew in between.
        return Err(HighdError::Format {
            file: job.path.into(),
            message: "the file changed while it was read (it is longer than when it was opened)".into(),
        });
    }
    (job.on_bytes)(body_start);
    let workers = rayon::current_num_threads().max(1) as u64;
    let n_ranges = ((len - body_start) / MIN_RANGE).clamp(1, workers);
    let ranges = split_ranges(job.path, body_start, len, n_ranges)?;

    let index = TrackIndex::new(job.metas);
    let bit_offset = bound_spans(job, len - body_start)?;
    let total_bits = bit_offset.last().copied().unwrap_or(0);
    let bits: Vec<AtomicU64> = (0..total_bits.div_ceil(64)).map(|_| AtomicU64::new(0)).collect();
    let in_order = width == TRACKS.len() && col_idx.iter().enumerate().all(|(i, &c)| i == c);
    let shared =
        Shared { job, index: &index, bit_offset: &bit_offset, bits: &bits, col_idx, width, in_order };

    let results: Vec<std::result::Result<RangeOutput, HighdError>> = ranges
        .par_iter()
        .enumerate()
        .map(|(i, &(start, end))| {
            let mut hasher = RangeHasher::new(len, start, end, i == 0);
            if i == 0 {
                hasher.feed(0, &head[..body_start as usize]);
            }
            let r = process_range(&shared, store_root, start, end, hasher);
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
        for o in &outputs {
            remove_part(o);
        }
        let base = count_lines_before(job.path, ranges[i].0)?;
        return Err(shift_line(e, base));
    }

    let mut issues = IssueSink::default();
    let mut line_base = 1u64; // the header
    let mut parts = Vec::new();
    let mut rows = 0;
    let mut segments = Vec::new();
    let mut rows_seen = 0;
    let mut digests = Vec::new();
    for o in outputs {
        digests.extend_from_slice(&o.digests);
        issues.merge(o.issues, line_base);
        rows_seen += o.rows_seen;
        if let Some((p, n)) = o.part {
            rows += n;
            parts.push((p, n));
        }
        segments.extend(o.segments.into_iter().map(|mut s| {
            s.first_line += line_base;
            s.last_line += line_base;
            if let Some((l, _)) = &mut s.gap {
                *l += line_base;
            }
            s
        }));
        line_base += o.lines;
    }
    if let Err(e) = check_tracks(&shared, &segments, rows_seen, &mut issues) {
        for (p, _) in &parts {
            let _ = std::fs::remove_file(p);
        }
        return Err(e);
    }
    Ok(TracksOutput { parts, rows, issues, hash: crate::hash::combine(len, &digests) })
}

fn remove_part(o: &RangeOutput) {
    if let Some((p, _)) = &o.part {
        let _ = std::fs::remove_file(p);
    }
}

/// Each track's first bit in the frame bitmap, plus the total at the end; an error at the tracksMeta line of
/// the first track whose span, alone or added to those before it, is far more than the file can hold
/// (`SPANS_PER_ROW` per possible row plus `SPAN_SLACK`): the bitmap is bounded by the file's size, not by
/// the claims.
fn bound_spans(job: &TracksJob<'_>, body_bytes: u64) -> Result<Vec<u64>> {
    let max_rows = body_bytes / MIN_ROW_BYTES + 1;
    let limit = max_rows * SPANS_PER_ROW + SPAN_SLACK;
    let mut offsets = Vec::with_capacity(job.metas.len() + 1);
    let mut total = 0u64;
    for m in job.metas {
        offsets.push(total);
        let n = span(m);
        total += n;
        if total > limit {
            let file_name = job
                .path
                .file_name()
                .map_or_else(|| job.path.display().to_string(), |f| f.to_string_lossy().into_owned());
            let message = if n > limit {
                format!(
                    "column finalFrame: track {}: initialFrame..finalFrame = {}..{} claims {n} frames, but {file_name} ({body_bytes} bytes of rows) can hold at most {max_rows} rows",
                    m.id, m.initial_frame, m.final_frame
                )
            } else {
                format!(
                    "column finalFrame: track {}: the frame spans of the tracks up to this one add up to {total} frames, but {file_name} ({body_bytes} bytes of rows) can hold at most {max_rows} rows",
                    m.id
                )
            };
            return Err(HighdError::At {
                file: job.meta_path.to_path_buf(),
                line: m.line,
                column: Some(job.meta_columns[4] + 1),
                message,
            });
        }
    }
    offsets.push(total);
    Ok(offsets)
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
    /// The header is exactly [`TRACKS`] in order: rows go through [`parse_in_order_from`] first.
    in_order: bool,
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
        HighdError::At { file, line, column, message } => {
            HighdError::At { file, line: line + base, column, message }
        }
        HighdError::TooManyWarnings { file, recording, limit, summary, mut first } => {
            first.line = first.line.map(|l| l + base);
            HighdError::TooManyWarnings { file, recording, limit, summary, first }
        }
        other => other,
    }
}

/// A tracks row's 11 integer and 14 float values, in [`TRACKS_INT`] and [`TRACKS_FLOAT`] order.
type RowValues = ([i32; 11], [f64; 14]);

/// Column buffers of one batch. A row's 32 values go first into a small row-major block (≈ 110 KB, which
/// stays in the core's cache) and move to their columns a column at a time every [`BLOCK_ROWS`] rows and
/// before the batch is written: each column then receives a run of contiguous values instead of one value
/// per row into 32 interleaved streams through memory (the batch's columns, ≈ 28 MB, do not fit in the
/// cache). The lane and acceleration-lane columns, 9 bytes a row, are still pushed a row at a time.
struct Columns {
    ints: [Vec<i32>; 11],
    floats: [Vec<f64>; 14],
    road: [Vec<f64>; 7],
    lane_from_right: Vec<Option<i32>>,
    accel: Vec<bool>,
    /// The recording id column, refilled per batch.
    recording: Vec<i32>,
    /// The latest rows' values, row-major, until [`BLOCK_ROWS`] of them are moved to the columns.
    block_ints: Vec<[i32; 11]>,
    block_floats: Vec<[f64; 21]>,
}

/// Rows kept row-major before they are moved to the columns a column at a time (128 and 2048 measured no
/// better). A divisor of [`BATCH_ROWS`], so a full batch has no rows left in the block.
const BLOCK_ROWS: usize = 512;
const _: () = assert!(BATCH_ROWS.is_multiple_of(BLOCK_ROWS));

impl Columns {
    /// Buffers for up to `rows` rows (at most a batch), allocated once.
    fn with_capacity(rows: usize) -> Columns {
        let n = rows.min(BATCH_ROWS);
        Columns {
            ints: std::array::from_fn(|_| Vec::with_capacity(n)),
            floats: std::array::from_fn(|_| Vec::with_capacity(n)),
            road: std::array::from_fn(|_| Vec::with_capacity(n)),
            lane_from_right: Vec::with_capacity(n),
            accel: Vec::with_capacity(n),
            recording: Vec::with_capacity(n),
            block_ints: Vec::with_capacity(BLOCK_ROWS),
            block_floats: Vec::with_capacity(BLOCK_ROWS),
        }
    }

    /// Stores a row: its values in the block, moved to the columns when the block is full.
    #[inline]
    fn push(&mut self, ints: [i32; 11], floats: &[f64; 14], road: &[f64; 7], lane: Option<i32>, accel: bool) {
        self.block_ints.push(ints);
        let mut f = [0f64; 21];
        f[..14].copy_from_slice(floats);
        f[14..].copy_from_slice(road);
        self.block_floats.push(f);
        self.lane_from_right.push(lane);
        self.accel.push(accel);
        if self.block_ints.len() == BLOCK_ROWS {
            self.drain_block();
        }
    }

    /// Moves the block's rows to the end of the columns.
    fn drain_block(&mut self) {
        for (k, col) in self.ints.iter_mut().enumerate() {
            col.extend(self.block_ints.iter().map(|r| r[k]));
        }
        for (k, col) in self.floats.iter_mut().chain(&mut self.road).enumerate() {
            col.extend(self.block_floats.iter().map(|r| r[k]));
        }
        self.block_ints.clear();
        self.block_floats.clear();
    }

    fn len(&self) -> usize {
        self.accel.len()
    }

    /// The batch as a row group of `writer` (columns in [`tracks_schema`] order); the buffers are emptied and
    /// keep their capacity for the next batch.
    fn write_to(&mut self, recording: i32, writer: &mut ColumnWriter) -> Result<()> {
        self.drain_block();
        let n = self.len();
        self.recording.clear();
        self.recording.resize(n, recording);
        let mut cols = Vec::with_capacity(TRACKS.len() + ROAD_FRAME.len() + 3);
        cols.push(ColumnValues::I32(&self.recording));
        let (mut ii, mut fi) = (0, 0);
        for i in 0..TRACKS.len() {
            if TRACKS_INT.contains(&i) {
                cols.push(ColumnValues::I32(&self.ints[ii]));
                ii += 1;
            } else {
                cols.push(ColumnValues::F64(&self.floats[fi]));
                fi += 1;
            }
        }
        for r in &self.road {
            cols.push(ColumnValues::F64(r));
        }
        cols.push(ColumnValues::OptI32(&self.lane_from_right));
        cols.push(ColumnValues::Bool(&self.accel));
        writer.write_row_group(&cols)?;
        for v in &mut self.ints {
            v.clear();
        }
        for v in self.floats.iter_mut().chain(&mut self.road) {
            v.clear();
        }
        self.lane_from_right.clear();
        self.accel.clear();
        Ok(())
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

/// Reads one range; on failure removes the part file it was writing.
fn process_range(
    sh: &Shared<'_>,
    store: &Path,
    start: u64,
    end: u64,
    hasher: RangeHasher,
) -> Result<RangeOutput> {
    let mut part = None;
    let r = read_range(sh, store, start, end, hasher, &mut part);
    if r.is_err()
        && let Some(p) = part
    {
        let _ = std::fs::remove_file(p);
    }
    r
}

/// `part` is set to the part file's path as soon as it is created; `hasher` is fed every byte read.
fn read_range(
    sh: &Shared<'_>,
    store: &Path,
    start: u64,
    end: u64,
    mut hasher: RangeHasher,
    part: &mut Option<PathBuf>,
) -> Result<RangeOutput> {
    let job = sh.job;
    let path = job.path;
    let mut f = File::open(path).map_err(io("open", path))?;
    f.seek(SeekFrom::Start(start)).map_err(io("seek", path))?;
    let mut reader = f.take(end - start);
    let schema = tracks_schema();
    let mut out = RangeOutput {
        part: None,
        segments: Vec::new(),
        lines: 0,
        rows_seen: 0,
        issues: IssueSink::default(),
        digests: Vec::new(),
    };
    let mut offset = start;
    let mut writer: Option<ColumnWriter> = None;
    let mut cols = Columns::with_capacity(((end - start) / MIN_ROW_BYTES + 1) as usize);
    let mut buf = vec![0u8; BUFFER];
    let mut filled = 0usize;
    let mut fields = Vec::with_capacity(32);
    let mut seg: Option<Segment> = None;
    loop {
        if job.abort.load(Ordering::Relaxed) {
            return Err(HighdError::Cancelled);
        }
        // The buffer (BUFFER > MAX_LINE + READ_STEP) never grows: a line that does not fit is over the limit.
        let want = (filled + READ_STEP).min(buf.len());
        let got = reader.read(&mut buf[filled..want]).map_err(io("read", path))?;
        hasher.feed(offset, &buf[filled..filled + got]);
        offset += got as u64;
        filled += got;
        let eof = got == 0;
        let upto = if eof {
            filled
        } else {
            match memchr::memrchr(b'\n', &buf[..filled]) {
                Some(i) => i + 1,
                None if filled > MAX_LINE => return Err(line_too_long(path, out.lines + 1)),
                None => continue,
            }
        };
        let chunk = &buf[..upto];
        let mut s = 0usize;
        while s < chunk.len() {
            out.lines += 1;
            // A row in the highD order is parsed in the pass that finds its end; any other line is cut at
            // its newline first and read column by column.
            let fast = if sh.in_order { parse_in_order_from(&chunk[s..]) } else { None };
            let values = match fast {
                Some((values, _, next)) => {
                    s += next;
                    values
                }
                None => {
                    let e = memchr::memchr(b'\n', &chunk[s..]).map_or(chunk.len(), |i| s + i);
                    if e - s > MAX_LINE {
                        return Err(line_too_long(path, out.lines));
                    }
                    let line = trim_cr(&chunk[s..e]);
                    s = e + 1;
                    if line.is_empty() {
                        continue;
                    }
                    parse_fields(sh, line, out.lines, &mut fields)?
                }
            };
            out.rows_seen += 1;
            store_row(sh, out.lines, values, &mut cols, &mut seg, &mut out)?;
            if cols.len() >= BATCH_ROWS {
                flush(&mut cols, &mut writer, part, store, job, &schema)?;
            }
        }
        (job.on_bytes)(upto as u64);
        buf.copy_within(upto..filled, 0);
        filled -= upto;
        if filled > MAX_LINE {
            return Err(line_too_long(path, out.lines + 1));
        }
        if eof {
            break;
        }
    }
    if cols.len() > 0 {
        flush(&mut cols, &mut writer, part, store, job, &schema)?;
    }
    if let Some(s) = seg.take() {
        out.segments.push(s);
    }
    out.digests = hasher.finish(path)?;
    out.part = writer.map(ColumnWriter::finish).transpose()?;
    Ok(out)
}

fn flush(
    cols: &mut Columns,
    writer: &mut Option<ColumnWriter>,
    part: &mut Option<PathBuf>,
    store: &Path,
    job: &TracksJob<'_>,
    schema: &SchemaRef,
) -> Result<()> {
    let w = match writer.take() {
        Some(w) => w,
        None => {
            let props =
                dlc_store::without_float_statistics(dlc_store::writer_properties(job.zstd_level), schema);
            let path = dlc_store::tmp_file(store, "tracks");
            *part = Some(path.clone());
            ColumnWriter::create(path, schema, props)?
        }
    };
    cols.write_to(job.recording as i32, writer.insert(w))
}

/// The 25 values of a row, split by [`split_fields`] and parsed column by column through the header's
/// column positions: the reference reader, whose errors name the line and column.
fn parse_fields(
    sh: &Shared<'_>,
    line: &[u8],
    line_no: u64,
    fields: &mut Vec<(usize, usize)>,
) -> Result<([i32; 11], [f64; 14])> {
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
        let v = &line[a..b];
        let at = FieldAt { file: job.path, line: line_no, column: c, name };
        match slot_of(i) {
            (true, k) => ints[k] = parse_i32(v, at)?,
            (false, k) => floats[k] = parse_f64(v, at)?,
        }
    }
    Ok((ints, floats))
}

/// One pass over a row of a file whose header is exactly [`TRACKS`] in order: each field parsed as it is
/// scanned, integers of at most 9 digits and plain decimals of at most 15 digits (the cases whose values are
/// exact, the same as [`parse_fields`] gives). `None` for anything else (another field count, an exponent, a
/// long or malformed number, anything but a line end after the last field): the caller then reads the row
/// with [`parse_fields`], which gives its value or its error. The scan keeps each decimal as its digits and
/// scale; the 14 divisions (one correctly rounded operation each, as in the reference) run after it, side by
/// side instead of each stalling the scan.
///
/// `line` starts at the row and may run on past it: the row ends where its last field does, which must be
/// the end of `line`, a `\n`, or a `\r` before either (the line [`trim_cr`] would give). Returns the values,
/// the row's length without its line end and the length with it, so a caller scanning a buffer of lines
/// finds each line's end in the same pass instead of searching for it first.
#[inline]
fn parse_in_order_from(line: &[u8]) -> Option<(RowValues, usize, usize)> {
    /// Skips an optional `+` or `-` at `i`; true for `-`.
    #[inline(always)]
    fn sign(line: &[u8], i: &mut usize) -> bool {
        match line.get(*i) {
            Some(&c @ (b'-' | b'+')) => {
                *i += 1;
                c == b'-'
            }
            _ => false,
        }
    }
    /// An optional sign and 1 to 9 digits, ending at a comma (or, for the last field, at the row's end).
    #[inline(always)]
    fn int(line: &[u8], pos: &mut usize, last: bool) -> Option<i32> {
        let mut i = *pos;
        let neg = sign(line, &mut i);
        let start = i;
        let mut v: i32 = 0;
        while let Some(&b) = line.get(i) {
            if b.is_ascii_digit() {
                if i - start == 9 {
                    return None;
                }
                v = v * 10 + i32::from(b - b'0');
                i += 1;
            } else {
                break;
            }
        }
        if i == start {
            return None;
        }
        *pos = end_of_field(line, i, last)?;
        Some(if neg { -v } else { v })
    }
    /// An optional sign, then 1 to 15 digits with at most one `.` among or around them: the digits as an
    /// integer, the number of them after the dot, and the sign. The loop only accumulates (wrapping: a
    /// field of more than 15 digits is refused after it, whatever it accumulated); the counts come from
    /// the positions of the dot and of the field's end.
    #[inline(always)]
    fn float(line: &[u8], pos: &mut usize) -> Option<(u64, u32, bool)> {
        let mut i = *pos;
        let neg = sign(line, &mut i);
        let start = i;
        let mut mantissa: u64 = 0;
        let mut dot = usize::MAX;
        while let Some(&b) = line.get(i) {
            match b {
                b'0'..=b'9' => mantissa = mantissa.wrapping_mul(10).wrapping_add(u64::from(b - b'0')),
                b'.' if dot == usize::MAX => dot = i,
                _ => break,
            }
            i += 1;
        }
        let seen_dot = dot != usize::MAX;
        let digits = i - start - usize::from(seen_dot);
        if digits == 0 || digits > 15 {
            return None;
        }
        let frac_digits = if seen_dot { i - dot - 1 } else { 0 };
        *pos = end_of_field(line, i, false)?;
        Some((mantissa, frac_digits as u32, neg))
    }
    /// The start of the next field: a comma must follow (or, for the last field, the row's end: the end of
    /// the bytes, a `\n`, or a `\r` before either; the row's end is returned).
    #[inline(always)]
    fn end_of_field(line: &[u8], i: usize, last: bool) -> Option<usize> {
        match (line.get(i), last) {
            (Some(b','), false) => Some(i + 1),
            (None | Some(b'\n'), true) => Some(i),
            (Some(b'\r'), true) if matches!(line.get(i + 1), None | Some(b'\n')) => Some(i),
            _ => None,
        }
    }
    let mut pos = 0usize;
    let mut ints = [0i32; 11];
    let mut floats = [0f64; 14];
    ints[0] = int(line, &mut pos, false)?;
    ints[1] = int(line, &mut pos, false)?;
    let mut mantissas = [0u64; 14];
    let mut scales = [0u32; 14];
    let mut signs = [0u64; 14];
    for k in 0..14 {
        let (m, d, neg) = float(line, &mut pos)?;
        (mantissas[k], scales[k], signs[k]) = (m, d, u64::from(neg) << 63);
    }
    for (k, v) in ints[2..].iter_mut().enumerate() {
        *v = int(line, &mut pos, k == 8)?;
    }
    for k in 0..14 {
        // Below 10^15 the digits convert exactly (as i64, one instruction), and the power of ten is exact:
        // the quotient is the correctly rounded value. It is not negative, so the sign is its top bit.
        let v = mantissas[k] as i64 as f64 / POW10[(scales[k] & 15) as usize];
        floats[k] = f64::from_bits(v.to_bits() | signs[k]);
    }
    // `pos` is the row's end; the line end after it is `\r\n`, `\r`, `\n` or nothing.
    let mut next = pos;
    if line.get(next) == Some(&b'\r') {
        next += 1;
    }
    if line.get(next) == Some(&b'\n') {
        next += 1;
    }
    Some(((ints, floats), pos, next))
}

/// [`parse_in_order_from`] on one line without its line end.
#[cfg(test)]
fn parse_in_order(line: &[u8]) -> Option<RowValues> {
    parse_in_order_from(line).filter(|&(_, len, _)| len == line.len()).map(|(v, _, _)| v)
}

/// Checks a parsed row (track, frame span, duplicates, neighbours, lane) and stores it with its road-frame
/// values.
#[inline]
fn store_row(
    sh: &Shared<'_>,
    line_no: u64,
    (ints, floats): RowValues,
    cols: &mut Columns,
    seg: &mut Option<Segment>,
    out: &mut RangeOutput,
) -> Result<()> {
    let job = sh.job;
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
            job.mode,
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
            job.mode,
        )?;
    } else {
        let bit = sh.bit_offset[t] + off as u64;
        let prev = sh.bits[(bit / 64) as usize].fetch_or(1 << (bit % 64), Ordering::Relaxed);
        if prev & (1 << (bit % 64)) != 0 {
            out.issues.push(
                issue(IssueKind::NonContiguousFrames, 0, format!("frame {frame} of track {id} occurs twice")),
                job.mode,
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
                job.mode,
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
            job.mode,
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
    let road = [frame_time(frame as i64, job.frame_rate), r.s, r.l, r.v_lon, r.v_lat, r.a_lon, r.a_lat];
    cols.push(ints, &floats, &road, lane_from_right, job.layout.is_acceleration_lane(lane));

    match seg {
        Some(s) if s.track == t => {
            if frame == s.last_frame + 1 {
                if lane != s.last_lane {
                    s.switches += 1;
                }
            } else {
                s.ordered = false;
                if frame > s.last_frame + 1 && s.gap.is_none() {
                    s.gap = Some((line_no, s.last_frame + 1));
                }
            }
            s.last_frame = frame;
            s.last_lane = lane;
            s.last_line = line_no;
            s.rows += 1;
        }
        _ => {
            if let Some(s) = seg.take() {
                out.segments.push(s);
            }
            *seg = Some(Segment {
                track: t,
                first_line: line_no,
                last_line: line_no,
                gap: None,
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

/// Track-level checks once every row is read, each naming a line: a track without rows and a wrong
/// numFrames or numLaneChanges at the claim's tracksMeta line; a missing frame at the tracks line where it
/// should be. A tracks file without any row is an error at its line 2.
fn check_tracks(sh: &Shared<'_>, segments: &[Segment], rows_seen: u64, issues: &mut IssueSink) -> Result<()> {
    let job = sh.job;
    let n = job.metas.len();
    if rows_seen == 0 && n > 0 {
        return Err(HighdError::At {
            file: job.path.to_path_buf(),
            line: 2,
            column: None,
            message: format!("expected rows after the header (tracksMeta lists {n} tracks), found none"),
        });
    }
    let mut rows = vec![0u64; n];
    let mut of_track: Vec<Vec<usize>> = vec![Vec::new(); n];
    // Lane-change count per track, None once its rows are not one ordered chain.
    let mut chain: Vec<Option<(i32, i32, i32)>> = vec![None; n]; // (last_frame, last_lane, switches)
    let mut broken = vec![false; n];
    for (k, s) in segments.iter().enumerate() {
        rows[s.track] += s.rows;
        of_track[s.track].push(k);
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
    let meta_name = |k: usize| (job.meta_columns[k] + 1, TRACKS_META[k].to_string());
    for (t, m) in job.metas.iter().enumerate() {
        let claim = |kind, col: usize, message: String| Issue {
            kind,
            file: job.meta_path.into(),
            line: Some(m.line),
            column: Some(meta_name(col)),
            recording: job.recording,
            track: Some(m.id as i64),
            frame: None,
            message,
        };
        let segs: Vec<&Segment> = of_track[t].iter().map(|&k| &segments[k]).collect();
        let Some(first) = segs.first() else {
            issues.push(
                claim(
                    IssueKind::RowCount,
                    0,
                    format!(
                        "track {} (frames {}..{}) has no rows in {}",
                        m.id,
                        m.initial_frame,
                        m.final_frame,
                        job.path.display()
                    ),
                ),
                job.mode,
            )?;
            continue;
        };
        let total = span(m);
        let base = sh.bit_offset[t];
        if let Some(missing) = (0..total).find(|k| {
            let bit = base + k;
            sh.bits[(bit / 64) as usize].load(Ordering::Relaxed) & (1 << (bit % 64)) == 0
        }) {
            let frame = (m.initial_frame as i64 + missing as i64) as i32;
            let (line, where_) = locate_missing(&segs, frame);
            issues.push(
                Issue {
                    kind: IssueKind::NonContiguousFrames,
                    file: job.path.into(),
                    line: Some(line),
                    column: Some((sh.col_idx[0] + 1, TRACKS[0].to_string())),
                    recording: job.recording,
                    track: Some(m.id as i64),
                    frame: Some(frame as i64),
                    message: format!(
                        "expected every frame of {}..{} (tracksMeta line {}), frame {frame} is missing {where_}",
                        m.initial_frame, m.final_frame, m.line
                    ),
                },
                job.mode,
            )?;
        }
        if rows[t] != m.num_frames.max(0) as u64 {
            issues.push(
                claim(
                    IssueKind::RowCount,
                    5,
                    format!(
                        "expected numFrames = {} rows, found {} in {} (the track's first row is line {})",
                        m.num_frames,
                        rows[t],
                        job.path.display(),
                        first.first_line
                    ),
                ),
                job.mode,
            )?;
        }
        if let (false, Some((_, _, switches))) = (broken[t], chain[t])
            && switches != m.num_lane_changes
        {
            issues.push(
                claim(
                    IssueKind::NumLaneChanges,
                    15,
                    format!(
                        "expected numLaneChanges = {}, found {switches} laneId switches in {} (lines {}..{})",
                        m.num_lane_changes,
                        job.path.display(),
                        first.first_line,
                        segs.last().map_or(first.last_line, |s| s.last_line)
                    ),
                ),
                job.mode,
            )?;
        }
    }
    Ok(())
}

/// The tracks line where `frame` of a track (its segments in file order, at least one) should be, and how
/// to say where it is.
fn locate_missing(segs: &[&Segment], frame: i32) -> (u64, &'static str) {
    if let Some(line) = segs.iter().find_map(|s| s.gap.filter(|g| g.1 == frame).map(|g| g.0)) {
        return (line, "before this line");
    }
    for w in segs.windows(2) {
        if w[0].last_frame == frame - 1 && w[1].first_frame > frame {
            return (w[1].first_line, "before this line");
        }
    }
    match (segs.first(), segs.last()) {
        (Some(f), _) if f.first_frame > frame => (f.first_line, "before this line, the track's first row"),
        (_, Some(l)) if l.last_frame < frame => (l.last_line, "after this line, the track's last row"),
        (Some(f), _) => (f.first_line, "(the track's first row is this line)"),
        _ => (0, ""),
    }
}

#[cfg(test)]
mod tests {
    use super::{BLOCK_ROWS, Columns, TRACKS, TrackIndex, parse_in_order, parse_in_order_from, slot_of};
    use crate::fields::{FieldAt, parse_f64, parse_i32, split_fields, trim_cr};

    /// The reference reader of a row in header order: split, then each column parsed on its own.
    fn reference(line: &[u8]) -> Option<([i32; 11], [f64; 14])> {
        let mut fields = Vec::new();
        split_fields(line, &mut fields);
        if fields.len() != TRACKS.len() {
            return None;
        }
        let (mut ints, mut floats) = ([0i32; 11], [0f64; 14]);
        for (i, &(a, b)) in fields.iter().enumerate() {
            let at = FieldAt { file: std::path::Path::new("t.csv"), line: 2, column: i, name: TRACKS[i] };
            match slot_of(i) {
                (true, k) => ints[k] = parse_i32(&line[a..b], at).ok()?,
                (false, k) => floats[k] = parse_f64(&line[a..b], at).ok()?,
            }
        }
        Some((ints, floats))
    }

    fn bits(v: &([i32; 11], [f64; 14])) -> (Vec<i32>, Vec<u64>) {
        (v.0.to_vec(), v.1.iter().map(|f| f.to_bits()).collect())
    }

    proptest::proptest! {
        /// The one-pass reader never accepts a row the reference rejects, and every row it accepts gets the
        /// reference's values bit for bit: rows of 23 to 27 fields drawn from ordinary numbers and from the
        /// shapes it must hand back (exponents, 10-digit integers, 16-digit decimals, stray signs and dots).
        #[test]
        fn one_pass_row_reader_agrees_with_the_reference(tokens in proptest::collection::vec(
            proptest::sample::select(vec![
                "0", "12", "-3", "+7", "999999999", "1000000000", "-2147483648", "12345678901",
                "0.5", "-12.25", "+1.5", "5.", ".5", "1e3", "1.0255e+03", "3.14159265358979", "1234567890123456",
                "1234567", "12345678", "123456.7", "1234567.8", ".123456", "-.5", "0.000001", "9999999", "405.00",
                ".", "-", "+", "", "abc", "1.2.3", "--1", "7 ", " 7", "0x10", "nan",
            ]),
            23..28,
        )) {
            let line = tokens.join(",");
            let want = reference(line.as_bytes());
            if let Some(got) = parse_in_order(line.as_bytes()) {
                proptest::prop_assert_eq!(Some(bits(&got)), want.as_ref().map(bits), "{}", line);
            }
        }
    }

    proptest::proptest! {
        /// Decimals of every length from none to past the 15 digits the one-pass reader takes, with and
        /// without sign and dot, in all 14 float columns: its values are the reference's, bit for bit, and it
        /// hands back only what it must (more than 15 digits).
        #[test]
        fn one_pass_decimals_agree_with_the_reference(
            floats in proptest::collection::vec("[+-]?[0-9]{0,9}\\.?[0-9]{0,8}", 14),
        ) {
            let line = format!("3,7,{},0,0,0,0,0,0,0,0,2", floats.join(","));
            let want = reference(line.as_bytes());
            let got = parse_in_order(line.as_bytes());
            let long = floats.iter().any(|f| f.bytes().filter(u8::is_ascii_digit).count() > 15);
            if got.is_some() || !long {
                proptest::prop_assert_eq!(got.as_ref().map(bits), want.as_ref().map(bits), "{}", line);
            }
        }
    }

    #[test]
    fn one_pass_row_reader_reads_a_highd_row_and_hands_back_odd_ones() {
        let row = "1,7,362.11,21.68,4.85,2.12,-32.80,0.01,0.02,0.00,0.00,0.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,2";
        let got = parse_in_order(row.as_bytes()).map(|v| bits(&v));
        assert_eq!(got, reference(row.as_bytes()).map(|v| bits(&v)));
        assert_eq!(got.map(|(i, f)| (i[1], f64::from_bits(f[0]), i[10])), Some((7, 362.11, 2)));
        // A negative zero stays negative (its sign bit), as the reference reads it.
        let neg = parse_in_order(row.replace("-32.80", "-0.00").as_bytes()).unwrap();
        assert_eq!(neg.1[4].to_bits(), (-0.0f64).to_bits());
        // An exponent, a 10-digit integer and a 26th field go to the reference reader.
        for odd in
            [row.replace("362.11", "3.6211e2"), row.replacen("1,7", "1,1000000007", 1), format!("{row},0")]
        {
            assert_eq!(parse_in_order(odd.as_bytes()), None, "{odd}");
        }
    }

    #[test]
    fn one_pass_row_reader_finds_the_line_end_as_trim_cr_would() {
        let row = "1,7,362.11,21.68,4.85,2.12,-32.80,0.01,0.02,0.00,0.00,0.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,2";
        let want = parse_in_order(row.as_bytes()).map(|v| bits(&v));
        assert!(want.is_some());
        let n = row.len();
        // (what follows the row, the row's length, the length with its line end)
        for (end, len, next) in
            [("\n3,7", n, n + 1), ("\r\n3,7", n, n + 2), ("", n, n), ("\r", n, n + 1), ("\n\n", n, n + 1)]
        {
            let buf = format!("{row}{end}");
            let got = parse_in_order_from(buf.as_bytes());
            assert_eq!(
                got.map(|(v, l, x)| (bits(&v), l, x)),
                want.clone().map(|w| (w, len, next)),
                "{end:?}"
            );
        }
        // Anything else after the last field is not a line end: the row goes to the reference reader,
        // which cuts the line at its newline and reports the field.
        for end in ["\rx\n", " \n", ",\n", "\r\r\n", "x"] {
            assert!(parse_in_order_from(format!("{row}{end}").as_bytes()).is_none(), "{end:?}");
        }
    }

    proptest::proptest! {
        /// Lines joined by every kind of line end, blank lines and none at the end: wherever the old path
        /// (cut at the next newline with memchr, then `trim_cr`) starts a line, the one-pass reader either
        /// hands the line back or reads the same line and steps to the same next line start.
        #[test]
        fn one_pass_line_ends_agree_with_memchr_and_trim_cr(parts in proptest::collection::vec((
            proptest::sample::select(vec![
                "1,7,362.11,21.68,4.85,2.12,-32.80,0.01,0.02,0.00,0.00,0.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,2",
                "2,7,1.5,2,3,4,5,6,7,8,9,10,11,12,13,14,0,0,0,0,3,0,0,0,-2", "", "x", "1,2",
            ]),
            proptest::sample::select(vec!["\n", "\r\n", "\r\r\n", "\r", "\rx\n", " \n", ""]),
        ), 1..8)) {
            let buf: String = parts.iter().map(|(row, end)| format!("{row}{end}")).collect();
            let buf = buf.as_bytes();
            let mut s = 0;
            while s < buf.len() {
                let e = memchr::memchr(b'\n', &buf[s..]).map_or(buf.len(), |i| s + i);
                if let Some((v, len, next)) = parse_in_order_from(&buf[s..]) {
                    proptest::prop_assert_eq!(&buf[s..s + len], trim_cr(&buf[s..e]));
                    proptest::prop_assert_eq!(s + next, (e + 1).min(buf.len()));
                    proptest::prop_assert_eq!(Some(bits(&v)), reference(&buf[s..s + len]).as_ref().map(bits));
                }
                s = e + 1;
            }
        }
    }

    #[test]
    fn rows_reach_their_columns_in_order_across_blocks() {
        // Every value distinct and traceable to its row and column, over two and a half blocks.
        let n = 2 * BLOCK_ROWS + BLOCK_ROWS / 2;
        let mut cols = Columns::with_capacity(n);
        for r in 0..n {
            let ints: [i32; 11] = std::array::from_fn(|k| (r * 100 + k) as i32);
            let floats: [f64; 14] = std::array::from_fn(|k| r as f64 + k as f64 / 100.0);
            let road: [f64; 7] = std::array::from_fn(|k| -(r as f64) - k as f64 / 100.0);
            cols.push(ints, &floats, &road, (r % 3 != 0).then_some(r as i32), r % 2 == 0);
            assert_eq!(cols.len(), r + 1);
        }
        cols.drain_block();
        for (k, c) in cols.ints.iter().enumerate() {
            assert_eq!(*c, (0..n).map(|r| (r * 100 + k) as i32).collect::<Vec<_>>(), "int column {k}");
        }
        for (k, c) in cols.floats.iter().enumerate() {
            assert_eq!(
                *c,
                (0..n).map(|r| r as f64 + k as f64 / 100.0).collect::<Vec<_>>(),
                "float column {k}"
            );
        }
        for (k, c) in cols.road.iter().enumerate() {
            assert_eq!(*c, (0..n).map(|r| -(r as f64) - k as f64 / 100.0).collect::<Vec<_>>(), "road {k}");
        }
        assert_eq!(
            cols.lane_from_right,
            (0..n).map(|r| (r % 3 != 0).then_some(r as i32)).collect::<Vec<_>>()
        );
        assert_eq!(cols.accel, (0..n).map(|r| r % 2 == 0).collect::<Vec<_>>());
        assert!(cols.block_ints.is_empty() && cols.block_floats.is_empty());
    }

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
