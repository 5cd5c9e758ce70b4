//! TensorBoard event files of a training run (`train --tensorboard`), written without
//! TensorFlow: scalars only.
//!
//! An event file is a sequence of TFRecord records — `u64` little-endian length, the masked
//! CRC-32C of those 8 bytes (`u32` LE), the data, the masked CRC-32C of the data — each holding
//! one protobuf `Event` (`wall_time` double = 1, `step` int64 = 2, `file_version` string = 3,
//! `summary` = 5), the first with `file_version = "brain.Event:2"`, the others a `Summary`
//! (`value` = 1, repeated) of `Value`s (`tag` string = 1, `simple_value` float = 2). That is
//! the layout of TensorFlow's `event.proto`/`summary.proto` and of the record writer of
//! tensorboardX.
//!
//! [`Mirror`] turns a run folder's `train.csv` and `checkpoints.csv` into scalars under the tag
//! names of skrl's agents (`Reward / Total reward (mean)`, `Loss / Policy loss`, `Policy /
//! Standard deviation`, …, see [`train_tag`]) and the evaluation metrics of each checkpoint as
//! `Eval / <column>`, each at step `env_steps` (transitions over all envs, so PPO and SAC
//! curves share an axis). The values are the CSV cells read back as `f32`, so the curves equal
//! the CSVs. Event files carry wall-clock times: they are outputs for people, never goldens,
//! and nothing the CSVs hold depends on them. They are appended to as TensorBoard expects
//! (a reader skips a cut-off last record), not written by rename like the run's other files.

use crate::base::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The CRC-32C (Castagnoli, reflected polynomial 0x82F63B78) of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    (c >> 1) ^ 0x82F6_3B78
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut c = !0u32;
    for &b in data {
        c = TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

/// TFRecord's masked CRC: the CRC-32C rotated right by 15 bits plus 0xa282ead8 (wrapping).
pub fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// `data` framed as one TFRecord record.
pub fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut r = Vec::with_capacity(data.len() + 16);
    r.extend_from_slice(&len);
    r.extend_from_slice(&masked_crc(&len).to_le_bytes());
    r.extend_from_slice(data);
    r.extend_from_slice(&masked_crc(data).to_le_bytes());
    r
}

/// The records' data in `bytes` (a whole event file), each CRC checked; `Err` says where the
/// framing breaks (a file cut off inside its last record is an error here).
pub fn read_records(bytes: &[u8]) -> std::result::Result<Vec<Vec<u8>>, String> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let head = bytes
            .get(at..at + 12)
            .ok_or(format!("record at byte {at}: header cut off"))?;
        let len_bytes = &head[..8];
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
        if u32::from_le_bytes(head[8..12].try_into().expect("4 bytes")) != masked_crc(len_bytes) {
            return Err(format!("record at byte {at}: length CRC mismatch"));
        }
        let data = bytes
            .get(at + 12..at + 12 + len)
            .ok_or(format!("record at byte {at}: data cut off"))?;
        let crc = bytes
            .get(at + 12 + len..at + 16 + len)
            .ok_or(format!("record at byte {at}: data CRC cut off"))?;
        if u32::from_le_bytes(crc.try_into().expect("4 bytes")) != masked_crc(data) {
            return Err(format!("record at byte {at}: data CRC mismatch"));
        }
        out.push(data.to_vec());
        at += 16 + len;
    }
    Ok(out)
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, ((field as u64) << 3) | wire as u64);
}

fn bytes_field(out: &mut Vec<u8>, field: u32, b: &[u8]) {
    key(out, field, 2);
    varint(out, b.len() as u64);
    out.extend_from_slice(b);
}

/// One decoded `Event` (the fields this module writes).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Event {
    /// Seconds since the Unix epoch.
    pub wall_time: f64,
    /// The step.
    pub step: i64,
    /// `brain.Event:2` in a file's first event, else empty.
    pub file_version: String,
    /// The summary's `(tag, simple_value)` pairs.
    pub scalars: Vec<(String, f32)>,
}

impl Event {
    /// The protobuf encoding (fields in number order; defaults omitted but `wall_time`).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        key(&mut out, 1, 1);
        out.extend_from_slice(&self.wall_time.to_le_bytes());
        if self.step != 0 {
            key(&mut out, 2, 0);
            varint(&mut out, self.step as u64);
        }
        if !self.file_version.is_empty() {
            bytes_field(&mut out, 3, self.file_version.as_bytes());
        }
        if !self.scalars.is_empty() {
            let mut summary = Vec::new();
            for (tag, v) in &self.scalars {
                let mut value = Vec::new();
                bytes_field(&mut value, 1, tag.as_bytes());
                key(&mut value, 2, 5);
                value.extend_from_slice(&v.to_le_bytes());
                bytes_field(&mut summary, 1, &value);
            }
            bytes_field(&mut out, 5, &summary);
        }
        out
    }

    /// Decodes what [`encode`](Self::encode) writes (unknown fields are skipped).
    pub fn decode(b: &[u8]) -> std::result::Result<Event, String> {
        let mut e = Event::default();
        for (field, val) in fields(b)? {
            match (field, val) {
                (1, Field::Fixed64(x)) => e.wall_time = f64::from_bits(x),
                (2, Field::Varint(x)) => e.step = x as i64,
                (3, Field::Bytes(s)) => {
                    e.file_version = String::from_utf8(s.to_vec()).map_err(|x| x.to_string())?
                }
                (5, Field::Bytes(summary)) => {
                    for (f, v) in fields(summary)? {
                        let (1, Field::Bytes(value)) = (f, v) else {
                            continue;
                        };
                        let (mut tag, mut x) = (String::new(), 0.0f32);
                        for (g, w) in fields(value)? {
                            match (g, w) {
                                (1, Field::Bytes(t)) => {
                                    tag =
                                        String::from_utf8(t.to_vec()).map_err(|x| x.to_string())?
                                }
                                (2, Field::Fixed32(bits)) => x = f32::from_bits(bits),
                                _ => {}
                            }
                        }
                        e.scalars.push((tag, x));
                    }
                }
                _ => {}
            }
        }
        Ok(e)
    }
}

enum Field<'a> {
    Varint(u64),
    Fixed64(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
}

fn fields(b: &[u8]) -> std::result::Result<Vec<(u32, Field<'_>)>, String> {
    let mut at = 0;
    let mut out = Vec::new();
    let read_varint = |at: &mut usize| -> std::result::Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *b.get(*at).ok_or("varint cut off")?;
            *at += 1;
            v |= ((byte & 0x7f) as u64) << shift;
            if byte & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("varint too long".into())
    };
    while at < b.len() {
        let k = read_varint(&mut at)?;
        let (field, wire) = ((k >> 3) as u32, k & 7);
        let take = |at: &mut usize, n: usize| -> std::result::Result<&[u8], String> {
            let s = b.get(*at..*at + n).ok_or("field cut off")?;
            *at += n;
            Ok(s)
        };
        let f = match wire {
            0 => Field::Varint(read_varint(&mut at)?),
            1 => Field::Fixed64(u64::from_le_bytes(take(&mut at, 8)?.try_into().expect("8"))),
            2 => {
                let n = read_varint(&mut at)? as usize;
                Field::Bytes(take(&mut at, n)?)
            }
            5 => Field::Fixed32(u32::from_le_bytes(take(&mut at, 4)?.try_into().expect("4"))),
            w => return Err(format!("wire type {w} not supported")),
        };
        out.push((field, f));
    }
    Ok(out)
}

/// Seconds since the Unix epoch, now.
fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// An event file being appended to.
pub struct EventWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl EventWriter {
    /// Creates `dir` (and parents) and a new event file in it,
    /// `events.out.tfevents.<unix seconds>.<host>.<pid>.ductbench`, starting with the
    /// `file_version` event.
    pub fn create(dir: &Path) -> Result<EventWriter> {
        let werr = |path: &Path| {
            let path = path.to_path_buf();
            move |source| Error::Write { path, source }
        };
        std::fs::create_dir_all(dir).map_err(werr(dir))?;
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .map(|h| h.trim().replace(['/', ' '], "_"))
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "localhost".into());
        let path = dir.join(format!(
            "events.out.tfevents.{}.{host}.{}.ductbench",
            now() as u64,
            std::process::id()
        ));
        let file = std::fs::OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .map_err(werr(&path))?;
        let mut w = EventWriter { path, file };
        w.write(&Event {
            wall_time: now(),
            file_version: "brain.Event:2".into(),
            ..Event::default()
        })?;
        Ok(w)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one event and flushes it to the OS (a reader sees it at once).
    pub fn write(&mut self, e: &Event) -> Result<()> {
        self.file
            .write_all(&record(&e.encode()))
            .and_then(|_| self.file.flush())
            .map_err(|source| Error::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// Appends one scalar at `step`, stamped now.
    pub fn scalar(&mut self, tag: &str, step: i64, value: f32) -> Result<()> {
        self.write(&Event {
            wall_time: now(),
            step,
            scalars: vec![(tag.to_string(), value)],
            ..Event::default()
        })
    }
}

/// The skrl tag of a `train.csv` column (`sac`: the SAC learner's file), `None` for the
/// columns that are not curves (`update`, `timestep`, `env_steps`, provenance). skrl's names
/// where skrl logs the quantity (its PPO and SAC agents' `track_data` calls); ours in its
/// style where it does not (`episodes`, `kl`).
pub fn train_tag(column: &str, sac: bool) -> Option<&'static str> {
    Some(match column {
        "mean_return" => "Reward / Total reward (mean)",
        "episodes" => "Episode / Episodes ended",
        "policy_loss" | "actor_loss" => "Loss / Policy loss",
        "value_loss" => "Loss / Value loss",
        "critic_loss" => "Loss / Critic loss",
        "entropy_loss" => "Loss / Entropy loss",
        "kl" => "Policy / KL divergence (mean)",
        "learning_rate" if sac => "Learning / Policy learning rate",
        "learning_rate" => "Learning / Learning rate",
        "std" => "Policy / Standard deviation",
        "alpha" => "Coefficient / Entropy coefficient",
        "q_mean" => "Q-network / Q1 (mean)",
        _ => return None,
    })
}

/// The tag of a `checkpoints.csv` column: `Eval / <column>`, `None` for `checkpoint`,
/// `env_steps` and provenance.
pub fn eval_tag(column: &str) -> Option<String> {
    match column {
        "checkpoint" | "env_steps" | "spec_hash" | "crate_version" => None,
        c => Some(format!("Eval / {c}")),
    }
}

/// Mirrors a run folder's `train.csv` and `checkpoints.csv` into an event file, row by row as
/// they grow ([`sync`](Self::sync)).
pub struct Mirror {
    run: PathBuf,
    dir: PathBuf,
    writer: Option<EventWriter>,
    train_rows: usize,
    eval_rows: usize,
}

impl Mirror {
    /// A mirror of run folder `run` into `dir`; nothing is written before the first
    /// [`sync`](Self::sync) that finds a row.
    pub fn new(run: &Path, dir: &Path) -> Mirror {
        Mirror {
            run: run.to_path_buf(),
            dir: dir.to_path_buf(),
            writer: None,
            train_rows: 0,
            eval_rows: 0,
        }
    }

    /// The event file, once one was created.
    pub fn path(&self) -> Option<&Path> {
        self.writer.as_ref().map(|w| w.path())
    }

    /// Appends the rows of `train.csv` and `checkpoints.csv` not mirrored yet. The first row
    /// written creates the event file, after removing this mirror's earlier files from `dir`
    /// (`*tfevents*.ductbench`: a resumed run's curves are written again from its first row,
    /// so the folder never holds a curve twice). A file that does not exist yet has no rows.
    pub fn sync(&mut self) -> Result<()> {
        let train = std::fs::read_to_string(self.run.join("train.csv")).unwrap_or_default();
        let eval = std::fs::read_to_string(self.run.join("checkpoints.csv")).unwrap_or_default();
        let mut events = Vec::new();
        let sac = train.starts_with("timestep,");
        self.train_rows = rows(&train, self.train_rows, &mut events, |c| {
            train_tag(c, sac).map(str::to_string)
        });
        self.eval_rows = rows(&eval, self.eval_rows, &mut events, eval_tag);
        if events.is_empty() {
            return Ok(());
        }
        if self.writer.is_none() {
            for e in std::fs::read_dir(&self.dir).into_iter().flatten().flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.contains("tfevents") && name.ends_with(".ductbench") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
            self.writer = Some(EventWriter::create(&self.dir)?);
        }
        let w = self.writer.as_mut().expect("created above");
        for (tag, step, v) in events {
            w.scalar(&tag, step, v)?;
        }
        Ok(())
    }
}

/// Pushes `(tag, env_steps, value)` for each cell of the data rows of `csv` after the first
/// `done`, returning the new row count; a row not ended by a newline (none is: the CSVs are
/// written whole) is left for later.
fn rows(
    csv: &str,
    done: usize,
    out: &mut Vec<(String, i64, f32)>,
    tag: impl Fn(&str) -> Option<String>,
) -> usize {
    let mut lines = csv.split_inclusive('\n');
    let Some(header) = lines.next() else {
        return done;
    };
    let Ok(head) = crate::experiment::doc::Csv::parse(header) else {
        return done;
    };
    let cols = head.header;
    let Some(steps_at) = cols.iter().position(|c| *c == "env_steps") else {
        return done;
    };
    let tags: Vec<Option<String>> = cols.iter().map(|c| tag(c)).collect();
    let mut n = 0;
    for line in lines {
        if !line.ends_with('\n') {
            break;
        }
        n += 1;
        if n <= done {
            continue;
        }
        // One complete line, read as a CSV record.
        let cells: Vec<String> = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes())
            .records()
            .next()
            .and_then(|r| r.ok())
            .map(|r| r.iter().map(str::to_string).collect())
            .unwrap_or_default();
        let step = cells
            .get(steps_at)
            .and_then(|s| s.parse::<i64>().ok())
            .unwrap_or(0);
        for (t, cell) in tags.iter().zip(&cells) {
            if let (Some(t), Ok(v)) = (t, cell.parse::<f64>()) {
                out.push((t.clone(), step, v as f32));
            }
        }
    }
    n.max(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_known_vectors() {
        // RFC 3720 (iSCSI) B.4 and the standard check value.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xffu8; 32]), 0x62A8_AB43);
        let inc: Vec<u8> = (0..32).collect();
        assert_eq!(crc32c(&inc), 0x46DD_794E);
        assert_eq!(crc32c(b""), 0);
        // TFRecord's mask of the empty string's CRC.
        assert_eq!(masked_crc(b""), 0xa282_ead8);
    }

    #[test]
    fn protobuf_bytes_are_the_known_encoding() {
        let e = Event {
            wall_time: 1.5,
            step: 300,
            file_version: String::new(),
            scalars: vec![("a".into(), 2.0)],
        };
        // 09 <f64 1.5> 10 ac 02 2a 0a 0a 08 0a 01 'a' 15 <f32 2.0>
        let mut want = vec![0x09];
        want.extend(1.5f64.to_le_bytes());
        want.extend([
            0x10, 0xac, 0x02, 0x2a, 0x0a, 0x0a, 0x08, 0x0a, 0x01, b'a', 0x15,
        ]);
        want.extend(2.0f32.to_le_bytes());
        assert_eq!(e.encode(), want);
    }

    #[test]
    fn events_round_trip_through_records_and_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path()).unwrap();
        w.scalar("Loss / Policy loss", 16384, -0.25).unwrap();
        w.scalar("Eval / finish_rate", 1 << 40, f32::NAN).unwrap();
        let bytes = std::fs::read(w.path()).unwrap();
        let recs = read_records(&bytes).unwrap();
        let ev: Vec<Event> = recs.iter().map(|r| Event::decode(r).unwrap()).collect();
        assert_eq!(ev.len(), 3);
        assert_eq!(ev[0].file_version, "brain.Event:2");
        assert!(ev[0].scalars.is_empty() && ev[0].wall_time > 1.6e9);
        assert_eq!(ev[1].step, 16384);
        assert_eq!(
            ev[1].scalars,
            vec![("Loss / Policy loss".to_string(), -0.25)]
        );
        assert_eq!(ev[2].step, 1 << 40);
        assert!(ev[2].scalars[0].1.is_nan());
        // A flipped byte and a cut-off record are refused.
        let mut bad = bytes.clone();
        let last = bad.len() - 6;
        bad[last] ^= 1;
        assert!(read_records(&bad)
            .unwrap_err()
            .contains("data CRC mismatch"));
        assert!(read_records(&bytes[..bytes.len() - 2]).is_err());
    }

    #[test]
    fn mirror_writes_each_row_once_and_replaces_its_old_files() {
        let run = tempfile::tempdir().unwrap();
        let tb = run.path().join("tb");
        let head = "update,env_steps,mean_return,episodes,policy_loss,value_loss,entropy_loss,\
                    kl,learning_rate,std,spec_hash,crate_version\n";
        let r1 = "1,64,nan,0,1.0e-1,2.0e0,3.0e-3,4.0e-4,1.0e-3,1.000000,abc,0.1.0\n";
        let r2 = "2,128,-3.250000,2,-1.0e-1,2.5e0,3.0e-3,4.0e-4,1.0e-3,0.990000,abc,0.1.0\n";
        std::fs::write(run.path().join("train.csv"), format!("{head}{r1}")).unwrap();
        let mut m = Mirror::new(run.path(), &tb);
        m.sync().unwrap();
        std::fs::write(run.path().join("train.csv"), format!("{head}{r1}{r2}")).unwrap();
        std::fs::write(
            run.path().join("checkpoints.csv"),
            "checkpoint,env_steps,finish_rate,spec_hash,crate_version\n2,128,0.250000,abc,0.1.0\n",
        )
        .unwrap();
        m.sync().unwrap();
        m.sync().unwrap();
        let read = |p: &Path| -> Vec<(String, i64, f32)> {
            read_records(&std::fs::read(p).unwrap())
                .unwrap()
                .iter()
                .map(|r| Event::decode(r).unwrap())
                .flat_map(|e| e.scalars.into_iter().map(move |(t, v)| (t, e.step, v)))
                .collect()
        };
        let got = read(m.path().unwrap());
        assert_eq!(got.len(), 2 * 8 + 1, "{got:?}");
        assert_eq!(got[0].0, "Reward / Total reward (mean)");
        assert!(got[0].2.is_nan());
        assert_eq!(got[8], ("Reward / Total reward (mean)".into(), 128, -3.25));
        assert_eq!(got[15], ("Policy / Standard deviation".into(), 128, 0.99));
        assert_eq!(got[16], ("Eval / finish_rate".into(), 128, 0.25));
        // A second mirror (a resumed run) writes everything again in a new file and removes
        // the first one.
        let old = m.path().unwrap().to_path_buf();
        std::thread::sleep(std::time::Duration::from_millis(1100));
        let mut m2 = Mirror::new(run.path(), &tb);
        m2.sync().unwrap();
        assert!(!old.exists());
        let bits = |v: Vec<(String, i64, f32)>| -> Vec<(String, i64, u32)> {
            v.into_iter().map(|(t, s, x)| (t, s, x.to_bits())).collect()
        };
        assert_eq!(bits(read(m2.path().unwrap())), bits(got));
        assert_eq!(std::fs::read_dir(&tb).unwrap().count(), 1);
    }
}
