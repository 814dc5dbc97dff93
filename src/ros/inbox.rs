//! The node's input queues (issue 12): what the subscriptions hand to the thread that
//! owns the [`crate::node::core::Core`], bounded per kind of input so that no peer can make
//! the node hold more than a fixed amount, and so that instructions never wait behind
//! a backlog of frames.
//!
//! Three lanes, each with its own rule:
//! - **frame**: one slot, the newest depth frame wins; replaced frames are counted.
//!   A capture wants the latest view, and a frame costs a decode and possibly an
//!   extractor pass, so a burst must not queue.
//! - **sensors** (joint states, camera height): a FIFO of at most `sensor_cap`, the
//!   oldest dropped and counted when full (the QoS depth of a sensor topic plays the
//!   same role in DDS).
//! - **undecodable** messages: a tally per topic (count and the last error), so that
//!   garbage takes no room from the sensors, whatever its rate.
//! - **commands** (instructions, contexts, capture requests, parameter sets): a FIFO
//!   that never drops. When it holds `command_cap` entries a producer is told to wait
//!   (and retries), which pushes back on the reliable DDS reader instead of growing.
//!
//! [`Inbox::take`] hands the consumer everything that waits, sensors first, then the
//! newest frame, then at most `commands_per_take` commands in order: an instruction
//! is answered after at most one frame, however many were sent before it.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::node::core::Dropped;

/// Lane sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InboxLimits {
    pub sensor_cap: usize,
    pub command_cap: usize,
    pub commands_per_take: usize,
}

impl Default for InboxLimits {
    /// Sensors: 64 (about a second of 50 Hz joint states). Commands: 1,000 (each is
    /// a sentence of at most a few kB once clipped), 64 handled per turn of the loop.
    fn default() -> Self {
        Self {
            sensor_cap: 64,
            command_cap: 1000,
            commands_per_take: 64,
        }
    }
}

/// What waited, in the order the consumer should handle it.
#[derive(Debug)]
pub struct Batch<F, S, C> {
    /// Per topic: undecodable messages since the last take, and the last one's error.
    pub undecodable: Vec<Undecodable>,
    pub sensors: Vec<S>,
    pub frame: Option<F>,
    pub commands: Vec<C>,
    /// Shutdown was requested (the batch still holds what was queued).
    pub shutdown: bool,
}

impl<F, S, C> Batch<F, S, C> {
    pub fn is_empty(&self) -> bool {
        self.undecodable.is_empty()
            && self.sensors.is_empty()
            && self.frame.is_none()
            && self.commands.is_empty()
    }
}

/// Messages on one topic that could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Undecodable {
    pub topic: String,
    pub count: u64,
    pub last_error: String,
}

struct Lanes<F, S, C> {
    /// One entry per topic name the node subscribes to (a fixed, small set).
    undecodable: Vec<Undecodable>,
    frame: Option<F>,
    sensors: VecDeque<S>,
    commands: VecDeque<C>,
    dropped: Dropped,
    shutdown: bool,
    closed: bool,
}

pub struct Inbox<F, S, C> {
    limits: InboxLimits,
    lanes: Mutex<Lanes<F, S, C>>,
    wake: Condvar,
}

impl<F, S, C> Inbox<F, S, C> {
    pub fn new(limits: InboxLimits) -> Self {
        Self {
            limits,
            lanes: Mutex::new(Lanes {
                undecodable: Vec::new(),
                frame: None,
                sensors: VecDeque::new(),
                commands: VecDeque::new(),
                dropped: Dropped::default(),
                shutdown: false,
                closed: false,
            }),
            wake: Condvar::new(),
        }
    }

    /// A producer that panicked while holding the lock left the lanes consistent
    /// (every update is one assignment or push), so a poisoned lock is used as is.
    fn lock(&self) -> MutexGuard<'_, Lanes<F, S, C>> {
        self.lanes.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn push_frame(&self, f: F) {
        let mut l = self.lock();
        if l.frame.replace(f).is_some() {
            l.dropped.frames += 1;
        }
        drop(l);
        self.wake.notify_one();
    }

    pub fn push_sensor(&self, s: S) {
        let mut l = self.lock();
        if l.sensors.len() >= self.limits.sensor_cap.max(1) {
            l.sensors.pop_front();
            l.dropped.sensors += 1;
        }
        l.sensors.push_back(s);
        drop(l);
        self.wake.notify_one();
    }

    /// Counts a message on `topic` that could not be decoded; `error` (clipped by the
    /// caller) replaces the topic's last error.
    pub fn note_undecodable(&self, topic: &str, error: String) {
        let mut l = self.lock();
        match l.undecodable.iter_mut().find(|u| u.topic == topic) {
            Some(u) => {
                u.count += 1;
                u.last_error = error;
            }
            None => l.undecodable.push(Undecodable {
                topic: topic.to_string(),
                count: 1,
                last_error: error,
            }),
        }
        drop(l);
        self.wake.notify_one();
    }

    /// Queues a command, or hands it back when the lane is full (the caller waits and
    /// tries again: commands are never dropped, and [`Self::note_command_wait`] counts
    /// the wait) or closed (the node is stopping).
    pub fn try_push_command(&self, c: C) -> Result<(), C> {
        let mut l = self.lock();
        if l.closed || l.commands.len() >= self.limits.command_cap.max(1) {
            return Err(c);
        }
        l.commands.push_back(c);
        drop(l);
        self.wake.notify_one();
        Ok(())
    }

    /// The lane was closed ([`Self::close_commands`]): a refused push will not succeed
    /// later, so the producer should stop retrying.
    pub fn commands_closed(&self) -> bool {
        self.lock().closed
    }

    /// A producer found the command lane full and waits.
    pub fn note_command_wait(&self) {
        self.lock().dropped.command_waits += 1;
    }

    /// No command enters from now on: what is queued is all that is left to handle.
    pub fn close_commands(&self) {
        self.lock().closed = true;
    }

    pub fn shut_down(&self) {
        self.lock().shutdown = true;
        self.wake.notify_all();
    }

    pub fn dropped(&self) -> Dropped {
        self.lock().dropped
    }

    /// Waits up to `timeout` for input, then takes what waits (possibly nothing).
    pub fn take(&self, timeout: Duration) -> Batch<F, S, C> {
        let deadline = Instant::now() + timeout;
        let mut l = self.lock();
        loop {
            let ready = l.frame.is_some()
                || !l.undecodable.is_empty()
                || !l.sensors.is_empty()
                || !l.commands.is_empty()
                || l.shutdown;
            let left = deadline.saturating_duration_since(Instant::now());
            if ready || left.is_zero() {
                break;
            }
            l = match self.wake.wait_timeout(l, left) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
        let n = l.commands.len().min(self.limits.commands_per_take.max(1));
        Batch {
            undecodable: std::mem::take(&mut l.undecodable),
            sensors: l.sensors.drain(..).collect(),
            frame: l.frame.take(),
            commands: l.commands.drain(..n).collect(),
            shutdown: l.shutdown,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Test = Inbox<u32, u32, u32>;

    fn inbox(sensor_cap: usize, command_cap: usize, per_take: usize) -> Test {
        Inbox::new(InboxLimits {
            sensor_cap,
            command_cap,
            commands_per_take: per_take,
        })
    }

    #[test]
    fn an_instruction_waits_behind_one_frame_at_most() {
        let q = inbox(8, 100, 64);
        for f in 0..1000 {
            q.push_frame(f);
        }
        q.try_push_command(7).unwrap();
        let b = q.take(Duration::ZERO);
        assert_eq!(b.frame, Some(999));
        assert_eq!(b.commands, [7]);
        assert_eq!(q.dropped().frames, 999);
        assert!(q.take(Duration::ZERO).is_empty());
    }

    #[test]
    fn sensors_keep_the_newest_and_count_the_rest() {
        let q = inbox(64, 10, 10);
        for s in 0..100 {
            q.push_sensor(s);
        }
        let b = q.take(Duration::ZERO);
        assert_eq!(b.sensors, (36..100).collect::<Vec<_>>());
        assert_eq!(q.dropped().sensors, 36);
    }

    /// Garbage is tallied per topic: a flood of it leaves every sensor reading in place.
    #[test]
    fn undecodable_messages_take_no_sensor_room() {
        let q = inbox(4, 4, 4);
        for s in 0..4 {
            q.push_sensor(s);
        }
        for i in 0..100_000 {
            q.note_undecodable("/joint_states", format!("bad {i}"));
        }
        q.note_undecodable("/depth", "short".to_string());
        let b = q.take(Duration::ZERO);
        assert_eq!(b.sensors, [0, 1, 2, 3]);
        assert_eq!(q.dropped().sensors, 0);
        assert_eq!(
            b.undecodable,
            [
                Undecodable {
                    topic: "/joint_states".into(),
                    count: 100_000,
                    last_error: "bad 99999".into()
                },
                Undecodable {
                    topic: "/depth".into(),
                    count: 1,
                    last_error: "short".into()
                }
            ]
        );
        assert!(q.take(Duration::ZERO).is_empty());
    }

    #[test]
    fn commands_are_never_dropped_and_keep_their_order() {
        let q = inbox(4, 4, 3);
        for c in 0..4 {
            q.try_push_command(c).unwrap();
        }
        assert_eq!(q.try_push_command(4), Err(4));
        assert_eq!(q.take(Duration::ZERO).commands, [0, 1, 2]);
        q.try_push_command(4).unwrap();
        assert_eq!(q.take(Duration::ZERO).commands, [3, 4]);
        // Closed (the node is stopping): nothing more enters.
        assert!(!q.commands_closed());
        q.close_commands();
        assert!(q.commands_closed());
        assert_eq!(q.try_push_command(5), Err(5));
        assert!(q.take(Duration::ZERO).commands.is_empty());
    }

    #[test]
    fn take_waits_for_input_or_the_timeout() {
        let q = std::sync::Arc::new(inbox(4, 4, 4));
        let t0 = Instant::now();
        assert!(q.take(Duration::from_millis(20)).is_empty());
        assert!(t0.elapsed() >= Duration::from_millis(20));
        let p = q.clone();
        let h = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(10));
            p.shut_down();
        });
        let b = q.take(Duration::from_secs(10));
        assert!(b.shutdown && b.is_empty());
        h.join().unwrap();
    }

    /// Two producers at once, one flooding frames and sensors, one sending commands
    /// through a small lane with retries: every command arrives once, in order.
    #[test]
    fn a_flood_of_frames_does_not_lose_or_reorder_commands() {
        let q = std::sync::Arc::new(inbox(8, 4, 2));
        let flood = {
            let q = q.clone();
            std::thread::spawn(move || {
                for i in 0..20_000 {
                    q.push_frame(i);
                    q.push_sensor(i);
                }
            })
        };
        let sender = {
            let q = q.clone();
            std::thread::spawn(move || {
                let t0 = Instant::now();
                for c in 0..500 {
                    let mut c = c;
                    // Bounded in time: the consumer drains until every command is in.
                    while t0.elapsed() < Duration::from_secs(30) {
                        match q.try_push_command(c) {
                            Ok(()) => break,
                            Err(back) => {
                                c = back;
                                std::thread::yield_now();
                            }
                        }
                    }
                }
            })
        };
        let mut got = Vec::new();
        let t0 = Instant::now();
        while got.len() < 500 && t0.elapsed() < Duration::from_secs(30) {
            let b = q.take(Duration::from_millis(5));
            assert!(b.sensors.len() <= 8);
            got.extend(b.commands);
        }
        flood.join().unwrap();
        sender.join().unwrap();
        assert_eq!(got, (0..500).collect::<Vec<_>>());
    }
}
