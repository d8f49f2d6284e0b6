//! Finishing the recording of a recorder that died (killed, crashed, out of disk space).
//!
//! The recorder ends a chunk and flushes it to the file every [`super::FLUSH_EVERY`], so a
//! killed recorder leaves every complete chunk on disk, only the MCAP summary and footer are
//! missing (and a chunk it was writing is cut). The launcher, which outlives it, reads the
//! readable prefix of the file (every record up to the first cut or damaged one, chunks
//! unpacked) and writes it again as a finished MCAP file, with a `recorder` metadata record
//! saying that the recording is incomplete and why. The result replaces `record.mcap`
//! atomically; when the disk has no room for a second copy, it is written over the original
//! (the repaired file is never larger than the prefix it is made of plus a small summary).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Cursor, Write};
use std::path::Path;

use mcap::records::Record;

use super::writer::write_options;
use super::RecordError;
use swarm_runtime::report::FileError;

/// What [`finish_unfinished`] recovered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Repaired {
    /// Messages kept (every channel, the view channels included).
    pub messages: u64,
    /// Log time of the newest message kept (Unix ns), if any.
    pub last_log_time: Option<u64>,
    /// Bytes of the original file after its readable prefix (a cut chunk), dropped.
    pub dropped_bytes: u64,
}

/// A finished MCAP file has a summary section (and its footer).
pub fn is_finished(buf: &[u8]) -> bool {
    matches!(mcap::Summary::read(buf), Ok(Some(_)))
}

/// Finishes `path` if it is an unfinished MCAP file: `Ok(None)` when it is finished already,
/// else what the repaired file holds. `note` goes into the `recorder` metadata record (with
/// `incomplete = true`).
pub fn finish_unfinished(path: &Path, note: &BTreeMap<String, String>) -> Result<Option<Repaired>, RecordError> {
    let buf = super::read_file(path)?;
    if is_finished(&buf) {
        return Ok(None);
    }
    let (bytes, repaired) = rewrite_prefix(&buf, note)?;
    replace(path, &bytes)?;
    Ok(Some(repaired))
}

/// The readable prefix of the unfinished MCAP `buf`, written again as a finished file.
pub fn rewrite_prefix(buf: &[u8], note: &BTreeMap<String, String>) -> Result<(Vec<u8>, Repaired), RecordError> {
    let mut w = write_options().create(Cursor::new(Vec::with_capacity(buf.len()))).map_err(err("starting"))?;
    // (records longer than the file are refused, so a cut length field allocates nothing)
    let records = mcap::read::LinearReader::new_with_options(buf, mcap::read::Options::IgnoreEndMagic.into())
        .map_err(RecordError::NotMcapBuffer)?;
    let mut repaired = Repaired { messages: 0, last_log_time: None, dropped_bytes: 0 };
    // the first record that does not parse is where the recorder was cut
    'file: for record in records {
        let Ok(record) = record else { break };
        let Record::Chunk { header, data } = record else {
            if copy_record(&mut w, record, &mut repaired)? {
                continue;
            }
            break;
        };
        let Ok(chunk) = mcap::read::ChunkReader::new(header, &data) else { break };
        for r in chunk {
            let Ok(r) = r else { break 'file };
            if !copy_record(&mut w, r, &mut repaired)? {
                break 'file;
            }
        }
    }
    let mut meta = note.clone();
    meta.insert("incomplete".into(), "true".into());
    meta.insert("messages".into(), repaired.messages.to_string());
    w.write_metadata(&mcap::records::Metadata { name: "recorder".into(), metadata: meta })
        .map_err(err("writing the recorder metadata"))?;
    w.finish().map_err(err("finishing"))?;
    let bytes = w.into_inner().into_inner();
    repaired.dropped_bytes = (buf.len() as u64).saturating_sub(kept_prefix(buf));
    Ok((bytes, repaired))
}

/// Copies one record of the old file into `w`; false at the end of its data section.
fn copy_record(w: &mut mcap::Writer<Cursor<Vec<u8>>>, r: Record<'_>, rep: &mut Repaired) -> Result<bool, RecordError> {
    match r {
        Record::Schema { header, data } => {
            w.add_schema_with_id(header.id, &header.name, &header.encoding, &data).map_err(err("copying a schema"))?;
        }
        Record::Channel(c) => {
            w.add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
                .map_err(err("copying a channel"))?;
        }
        Record::Message { header, data } => {
            w.write_to_known_channel(&header, &data).map_err(err("copying a message"))?;
            rep.messages += 1;
            rep.last_log_time = Some(rep.last_log_time.map_or(header.log_time, |t| t.max(header.log_time)));
        }
        Record::Metadata(m) => w.write_metadata(&m).map_err(err("copying a metadata record"))?,
        Record::Attachment { header, data, .. } => {
            let a = mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data: Cow::Borrowed(data.as_ref()),
            };
            w.attach(&a).map_err(err("copying an attachment"))?;
        }
        Record::DataEnd(_) | Record::Footer(_) => return Ok(false),
        // indexes and statistics are written anew by the writer
        _ => {}
    }
    Ok(true)
}

/// Length of the part of `buf` made of whole top-level records (magic included).
fn kept_prefix(buf: &[u8]) -> u64 {
    let mut at = mcap::MAGIC.len();
    while let (Some(_op), Some(len)) = (buf.get(at), buf.get(at + 1..at + 9)) {
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes"));
        let end = (at as u64 + 9).saturating_add(len);
        if end > buf.len() as u64 {
            break;
        }
        at = end as usize;
    }
    at as u64
}

fn err(what: &'static str) -> impl Fn(mcap::McapError) -> RecordError {
    move |error| RecordError::Mcap { what, error }
}

/// Replaces `path` by `bytes`: atomically when there is room for both, else in place.
fn replace(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    match swarm_runtime::report::write_atomic(path, bytes) {
        Ok(()) => Ok(()),
        Err(e) if e.raw_os_error() == Some(libc::ENOSPC) => {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .truncate(true)
                .open(path)
                .map_err(FileError::to("cannot open", path))?;
            f.write_all(bytes).and_then(|()| f.sync_data()).map_err(FileError::to("writing", path))?;
            Ok(())
        }
        Err(e) => Err(FileError { verb: "cannot write", path: path.to_path_buf(), error: e }.into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::MessageHeader;

    fn recording(messages: u32) -> Vec<u8> {
        let mut w = write_options().chunk_size(Some(256)).create(Cursor::new(Vec::new())).unwrap();
        let s = w.add_schema("S", "ros1msg", b"uint32 x").unwrap();
        let c = w.add_channel(s, "swarm/truth", "ros1", &BTreeMap::new()).unwrap();
        w.write_metadata(&mcap::records::Metadata { name: "swarm".into(), metadata: BTreeMap::new() }).unwrap();
        for i in 0..messages {
            let h = MessageHeader { channel_id: c, sequence: i, log_time: u64::from(i), publish_time: 0 };
            w.write_to_known_channel(&h, &i.to_le_bytes()).unwrap();
            if i % 10 == 9 {
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    fn messages(buf: &[u8]) -> Vec<u64> {
        mcap::MessageStream::new(buf).unwrap().map(|m| m.unwrap().log_time).collect()
    }

    #[test]
    fn a_cut_recording_becomes_a_finished_file_with_its_whole_chunks() {
        let full = recording(100);
        // cut in the middle of the data: whole chunks of 10 messages survive
        let cut = &full[..full.len() / 2];
        assert!(!is_finished(cut));
        let (fixed, rep) = rewrite_prefix(cut, &BTreeMap::from([("ended".into(), "killed".into())])).unwrap();
        assert!(is_finished(&fixed));
        let got = messages(&fixed);
        assert!(!got.is_empty() && got.len() < 100 && got.len().is_multiple_of(10), "{} messages", got.len());
        assert_eq!(got, (0..got.len() as u64).collect::<Vec<_>>(), "a prefix, in order");
        assert_eq!(rep.messages, got.len() as u64);
        assert_eq!(rep.last_log_time, got.last().copied());
        assert!(rep.dropped_bytes > 0);
        let summary = mcap::Summary::read(&fixed).unwrap().unwrap();
        let names: Vec<String> = summary
            .metadata_indexes
            .iter()
            .map(|i| mcap::read::metadata(&fixed, i).unwrap())
            .map(|m| format!("{}:{}", m.name, m.metadata.get("incomplete").cloned().unwrap_or_default()))
            .collect();
        assert_eq!(names, ["swarm:", "recorder:true"]);
    }

    #[test]
    fn a_finished_recording_is_left_alone() {
        let dir = std::env::temp_dir().join(format!("swarm-repair-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("r.mcap");
        std::fs::write(&p, recording(20)).unwrap();
        assert_eq!(finish_unfinished(&p, &BTreeMap::new()).unwrap(), None);
        let full = recording(20);
        std::fs::write(&p, &full[..full.len() - 40]).unwrap();
        let rep = finish_unfinished(&p, &BTreeMap::new()).unwrap().expect("repaired");
        assert_eq!(messages(&std::fs::read(&p).unwrap()).len() as u64, rep.messages);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
