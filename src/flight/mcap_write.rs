//! Writing MCAP: derived (or copied) channels as standard `beco.Sample` JSON messages,
//! schema encoding `jsonschema`, message encoding `json`, `log_time = publish_time` = the
//! sample time in ns; the model spec that produced them as the attachment `spec.toml`;
//! the `flight` metadata record; zstd chunks with the usual indexes and summary, so any
//! MCAP reader (and Foxglove's Plot panel) reads the file. Values are written with the
//! shortest decimal that reads back to the same `f64`; a non-finite sample is written as
//! `{"value": null}` (JSON has no NaN), which `beco` reads back as NaN.
//!
//! The file is written to a temporary path beside the target and renamed over it by
//! [`McapWriter::finish`] (the convention of [`crate::io`]); a writer dropped without
//! `finish`, or a failed one, removes its temporary file and leaves the target as it was.

use super::json::{block_sample_time_ns, BlockOut, SampleOut};
use super::mcap_read::SPEC_ATTACHMENT_NAME;
use super::{FlightError, FlightMetadata, BLOCK_SCHEMA, FLIGHT_METADATA_NAME, SAMPLE_SCHEMA};
use crate::io::OutputError;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// JSON schema of `beco.Sample`.
pub const SAMPLE_SCHEMA_JSON: &str = r#"{"title":"beco.Sample","description":"One sample; its time is the message log_time (ns).","type":"object","properties":{"value":{"type":"number"}},"required":["value"]}"#;
/// JSON schema of `beco.Block`.
pub const BLOCK_SCHEMA_JSON: &str = r#"{"title":"beco.Block","description":"Uniformly sampled values; sample i is at start_time_ns + round(i * 1e9 / sample_rate_hz) ns.","type":"object","properties":{"start_time_ns":{"type":"integer"},"sample_rate_hz":{"type":"number"},"values":{"type":"array","items":{"type":"number"}}},"required":["start_time_ns","sample_rate_hz","values"]}"#;

/// A channel added to a [`McapWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelId(usize);

/// The times of the samples given to [`McapWriter::write_samples`].
#[derive(Debug, Clone, Copy)]
pub enum SampleTimes<'a> {
    /// Sample i at `t0_ns + round(i · 10⁹ / sample_rate_hz)` ns.
    Uniform { t0_ns: i64, sample_rate_hz: f64 },
    /// One time stamp per sample, in ns.
    Stamps(&'a [i64]),
}

struct ChannelState {
    mcap_id: u16,
    topic: String,
    sequence: u32,
    block: bool,
}

/// Writes derived channels to an MCAP file: `create`, `add_channel`, `write_samples`,
/// `finish`.
pub struct McapWriter {
    path: PathBuf,
    temporary: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    sample_schema: u16,
    block_schema: Option<u16>,
    channels: Vec<ChannelState>,
    buffer: Vec<u8>,
}

impl McapWriter {
    /// Starts `path` (written to a temporary file until [`finish`](Self::finish)), with the
    /// spec text as the attachment `spec.toml` and `flight` as the `flight` metadata record.
    pub fn create(
        path: &Path,
        spec_text: Option<&str>,
        flight: &FlightMetadata,
    ) -> Result<Self, FlightError> {
        let temporary = crate::io::temporary_beside(path);
        let file = File::create(&temporary).map_err(|e| OutputError::unwritable(path, e))?;
        let mut this = McapWriter {
            path: path.to_path_buf(),
            temporary,
            writer: None,
            sample_schema: 0,
            block_schema: None,
            channels: Vec::new(),
            buffer: Vec::new(),
        };
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .library(format!("beco {}", env!("CARGO_PKG_VERSION")));
        let writer = options.create(BufWriter::new(file));
        let mut writer = writer.map_err(|e| this.error(e))?;
        this.sample_schema = writer
            .add_schema(SAMPLE_SCHEMA, "jsonschema", SAMPLE_SCHEMA_JSON.as_bytes())
            .map_err(|e| this.error(e))?;
        let metadata = mcap::records::Metadata {
            name: FLIGHT_METADATA_NAME.to_string(),
            metadata: flight.to_map(),
        };
        writer
            .write_metadata(&metadata)
            .map_err(|e| this.error(e))?;
        if let Some(text) = spec_text {
            let attachment = mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: SPEC_ATTACHMENT_NAME.to_string(),
                media_type: "application/toml".to_string(),
                data: text.as_bytes().into(),
            };
            writer.attach(&attachment).map_err(|e| this.error(e))?;
        }
        this.writer = Some(writer);
        Ok(this)
    }

    /// A failure to write the file (the mcap writer's errors are its I/O's).
    fn error(&self, error: impl std::fmt::Display) -> FlightError {
        OutputError::unwritable(&self.path, error).into()
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, FlightError> {
        let path = &self.path;
        self.writer
            .as_mut()
            .ok_or_else(|| OutputError::unwritable(path, "the writer already failed").into())
    }

    /// Adds a `beco.Sample` channel on `topic` with channel metadata `unit`.
    pub fn add_channel(&mut self, topic: &str, unit: &str) -> Result<ChannelId, FlightError> {
        let schema = self.sample_schema;
        self.add(topic, unit, schema, false)
    }

    /// Adds a `beco.Block` channel (many samples per message, for high rates).
    pub fn add_block_channel(&mut self, topic: &str, unit: &str) -> Result<ChannelId, FlightError> {
        let schema = match self.block_schema {
            Some(id) => id,
            None => {
                let added = self.writer()?.add_schema(
                    BLOCK_SCHEMA,
                    "jsonschema",
                    BLOCK_SCHEMA_JSON.as_bytes(),
                );
                let id = added.map_err(|e| self.error(e))?;
                self.block_schema = Some(id);
                id
            }
        };
        self.add(topic, unit, schema, true)
    }

    fn add(
        &mut self,
        topic: &str,
        unit: &str,
        schema: u16,
        block: bool,
    ) -> Result<ChannelId, FlightError> {
        if self.channels.iter().any(|c| c.topic == topic) {
            return Err(self.error(format!("topic {topic} added twice")));
        }
        let metadata = BTreeMap::from([("unit".to_string(), unit.to_string())]);
        let added = self.writer()?.add_channel(schema, topic, "json", &metadata);
        let mcap_id = added.map_err(|e| self.error(e))?;
        self.channels.push(ChannelState {
            mcap_id,
            topic: topic.to_string(),
            sequence: 0,
            block,
        });
        Ok(ChannelId(self.channels.len() - 1))
    }

    /// Writes samples to a `beco.Sample` channel, one message per sample.
    pub fn write_samples(
        &mut self,
        channel: ChannelId,
        times: SampleTimes<'_>,
        values: &[f64],
    ) -> Result<(), FlightError> {
        let state = self.channel(channel)?;
        if state.block {
            let topic = state.topic.clone();
            return Err(self.error(format!("{topic} is a beco.Block channel: use write_block")));
        }
        if let SampleTimes::Stamps(stamps) = times {
            if stamps.len() != values.len() {
                let problem = format!("{} time stamps for {} samples", stamps.len(), values.len());
                return Err(self.error(problem));
            }
        }
        if let SampleTimes::Uniform { sample_rate_hz, .. } = times {
            self.check_rate(sample_rate_hz)?;
        }
        for (i, &value) in values.iter().enumerate() {
            let time_ns = match times {
                SampleTimes::Uniform {
                    t0_ns,
                    sample_rate_hz,
                } => block_sample_time_ns(t0_ns, sample_rate_hz, i),
                SampleTimes::Stamps(stamps) => stamps[i],
            };
            self.buffer.clear();
            serde_json::to_writer(&mut self.buffer, &SampleOut { value })
                .map_err(|e| self.error(e))?;
            self.write_message(channel, time_ns)?;
        }
        Ok(())
    }

    /// Writes one `beco.Block` message: `values` sampled at `sample_rate_hz` from
    /// `start_time_ns` (the message's log time).
    pub fn write_block(
        &mut self,
        channel: ChannelId,
        start_time_ns: i64,
        sample_rate_hz: f64,
        values: &[f64],
    ) -> Result<(), FlightError> {
        if !self.channel(channel)?.block {
            let topic = self.channel(channel)?.topic.clone();
            return Err(self.error(format!(
                "{topic} is a beco.Sample channel: use write_samples"
            )));
        }
        self.check_rate(sample_rate_hz)?;
        self.buffer.clear();
        let block = BlockOut {
            start_time_ns,
            sample_rate_hz,
            values,
        };
        serde_json::to_writer(&mut self.buffer, &block).map_err(|e| self.error(e))?;
        self.write_message(channel, start_time_ns)
    }

    fn check_rate(&self, sample_rate_hz: f64) -> Result<(), FlightError> {
        if sample_rate_hz.is_finite() && sample_rate_hz > 0.0 {
            Ok(())
        } else {
            Err(self.error(format!(
                "sample rate {sample_rate_hz} Hz (must be positive and finite)"
            )))
        }
    }

    fn channel(&self, channel: ChannelId) -> Result<&ChannelState, FlightError> {
        self.channels
            .get(channel.0)
            .ok_or_else(|| self.error("unknown channel id"))
    }

    fn write_message(&mut self, channel: ChannelId, time_ns: i64) -> Result<(), FlightError> {
        let state = &mut self.channels[channel.0];
        let Ok(log_time) = u64::try_from(time_ns) else {
            let problem = format!(
                "{}: time {time_ns} ns is negative (MCAP log times are unsigned)",
                state.topic
            );
            return Err(self.error(problem));
        };
        let header = mcap::records::MessageHeader {
            channel_id: state.mcap_id,
            sequence: state.sequence,
            log_time,
            publish_time: log_time,
        };
        state.sequence = state.sequence.wrapping_add(1);
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.error("the writer already failed"));
        };
        if let Err(e) = writer.write_to_known_channel(&header, &self.buffer) {
            return Err(self.error(e));
        }
        Ok(())
    }

    /// Writes the summary and footer, then renames the file into place.
    pub fn finish(mut self) -> Result<(), FlightError> {
        let mut writer = self
            .writer
            .take()
            .ok_or_else(|| self.error("the writer already failed"))?;
        writer.finish().map_err(|e| self.error(e))?;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| self.error(e.into_error()))?;
        file.sync_all().map_err(|e| self.error(e))?;
        std::fs::rename(&self.temporary, &self.path).map_err(|e| self.error(e))
    }
}

impl Drop for McapWriter {
    /// Removes the temporary file of a writer that did not finish (after `finish` it is gone).
    fn drop(&mut self) {
        drop(self.writer.take());
        let _ = std::fs::remove_file(&self.temporary);
    }
}
