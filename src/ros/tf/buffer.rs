//! The TF buffer: the frame tree, a bounded history per dynamic edge, and lookups at a stamp.

use std::collections::{HashMap, VecDeque};

use super::error::{InsertError, LookupError};
use super::transform::{NotRigid, Transform};
use crate::ros::clock::Nanos;
use crate::ros::msg::{TFMessage, TransformStamped};

/// Where a transform came from, which fixes how long it is valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// From `/tf`: valid at its stamp, interpolated between stamps, kept for the buffer duration.
    Dynamic,
    /// From `/tf_static`: valid at every stamp; a newer one replaces it.
    Static,
}

impl Kind {
    /// The topic transforms of this kind come on.
    pub fn topic(self) -> &'static str {
        match self {
            Kind::Dynamic => "/tf",
            Kind::Static => "/tf_static",
        }
    }
}

/// The transforms between frames received on `/tf` and `/tf_static`, and the transform between
/// any two connected frames at a stamp.
///
/// Each frame has at most one parent, fixed by the first transform naming it as child; the edge
/// from a child to its parent is static or dynamic, fixed likewise. A dynamic edge keeps its
/// samples of the last `duration` before its own newest one (plus the one just before that, so
/// that a stamp exactly `duration` old still lies between two), at most `capacity` of them.
/// Frames are never forgotten (as in tf2); [`Self::clear`] forgets the dynamic edges.
#[derive(Debug, Clone)]
pub struct TfBuffer {
    /// Frame index by name.
    index: HashMap<String, usize>,
    /// Every frame an accepted transform named, by index.
    frames: Vec<Frame>,
    duration: Nanos,
    tolerance: Nanos,
    capacity: usize,
}

#[derive(Debug, Clone)]
struct Frame {
    name: String,
    /// The edge to the parent; `None` for a root.
    link: Option<Link>,
}

#[derive(Debug, Clone)]
struct Link {
    parent: usize,
    samples: Samples,
}

#[derive(Debug, Clone)]
enum Samples {
    Static(Transform),
    /// Oldest first, never empty, no two at one stamp.
    Dynamic(VecDeque<(Nanos, Transform)>),
}

impl Samples {
    fn kind(&self) -> Kind {
        match self {
            Samples::Static(_) => Kind::Static,
            Samples::Dynamic(_) => Kind::Dynamic,
        }
    }
}

/// Why an edge has no sample at a stamp, before the frames are named.
enum Gap {
    Before { oldest: Nanos },
    After { newest: Nanos },
}

impl TfBuffer {
    /// An empty buffer whose dynamic edges span `duration` (ns; the `tf_buffer_duration`
    /// parameter) with at most `capacity` samples each (at least 2), and hold their newest sample
    /// for stamps up to `tolerance` (ns) after it.
    pub fn new(duration: Nanos, tolerance: Nanos, capacity: usize) -> Self {
        TfBuffer {
            index: HashMap::new(),
            frames: Vec::new(),
            duration: duration.max(0),
            tolerance: tolerance.max(0),
            capacity: capacity.max(2),
        }
    }

    /// Adds the transform from `child` to `parent` (`child`'s pose in `parent`) valid at `stamp`
    /// (ns; ignored for a static one). One at a stamp already kept replaces that sample. A
    /// refused transform changes nothing.
    pub fn insert(
        &mut self,
        parent: &str,
        child: &str,
        stamp: Nanos,
        transform: Transform,
        kind: Kind,
    ) -> Result<(), InsertError> {
        if parent.is_empty() || child.is_empty() {
            return Err(InsertError::EmptyFrameId {
                parent: parent.into(),
                child: child.into(),
            });
        }
        if parent == child {
            return Err(InsertError::SelfTransform {
                frame: parent.into(),
            });
        }
        if !transform.is_finite() {
            return Err(InsertError::NotRigid {
                parent: parent.into(),
                child: child.into(),
                stamp,
                problem: NotRigid::NotFinite { what: "Transform" },
            });
        }
        let parent_ix = self.index.get(parent).copied();
        let child_ix = self.index.get(child).copied();
        if let Some(c) = child_ix {
            if let Some(link) = &self.frames[c].link {
                if Some(link.parent) != parent_ix {
                    return Err(InsertError::SecondParent {
                        child: child.into(),
                        parent: self.frames[link.parent].name.clone(),
                        second: parent.into(),
                    });
                }
                return self.add_sample(c, stamp, transform, kind);
            }
        }
        if let (Some(p), Some(c)) = (parent_ix, child_ix) {
            if self.descends(p, c) {
                return Err(InsertError::Loop {
                    parent: parent.into(),
                    child: child.into(),
                });
            }
        }
        let parent = self.intern(parent);
        let child = self.intern(child);
        let samples = match kind {
            Kind::Static => Samples::Static(transform),
            Kind::Dynamic => Samples::Dynamic(VecDeque::from([(stamp, transform)])),
        };
        self.frames[child].link = Some(Link { parent, samples });
        Ok(())
    }

    /// Adds one `geometry_msgs/TransformStamped`, refusing numbers that are not a rigid
    /// transform (see [`Transform::from_msg`]) and whatever [`Self::insert`] refuses.
    pub fn insert_msg(&mut self, msg: &TransformStamped, kind: Kind) -> Result<(), InsertError> {
        let stamp = msg.header.stamp.to_nanos();
        let transform =
            Transform::from_msg(&msg.transform).map_err(|problem| InsertError::NotRigid {
                parent: msg.header.frame_id.clone(),
                child: msg.child_frame_id.clone(),
                stamp,
                problem,
            })?;
        self.insert(
            &msg.header.frame_id,
            &msg.child_frame_id,
            stamp,
            transform,
            kind,
        )
    }

    /// Adds every transform of a `tf2_msgs/TFMessage` in order, as tf2 does: each is taken or
    /// refused alone. Returns the refusals (empty, and not allocated, when all were taken).
    pub fn insert_message(&mut self, msg: &TFMessage, kind: Kind) -> Vec<InsertError> {
        msg.transforms
            .iter()
            .filter_map(|t| self.insert_msg(t, kind).err())
            .collect()
    }

    /// The transform from `source` to `target` at `stamp` (ns): it maps coordinates in `source`
    /// to coordinates in `target` (`source`'s pose in `target`), as tf2's
    /// `lookupTransform(target, source, stamp)`.
    ///
    /// The path goes from `source` up to the lowest common ancestor and down to `target`; only
    /// its edges need a sample at `stamp`. A static edge is valid at every stamp; a dynamic one
    /// is interpolated between its two samples around `stamp` (translation linearly, rotation by
    /// slerp), holds its newest sample up to the tolerance after it, and is refused beyond
    /// ([`LookupError::Extrapolation`], with the amount) and before its oldest sample. A frame to
    /// itself is the identity, known or not.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp: Nanos,
    ) -> Result<Transform, LookupError> {
        if target == source {
            return Ok(Transform::identity());
        }
        let (t, s) = (self.frame(target)?, self.frame(source)?);
        let ((t_root, t_depth), (s_root, s_depth)) = (self.root(t), self.root(s));
        if t_root != s_root {
            return Err(LookupError::NotConnected {
                target_frame: target.into(),
                source_frame: source.into(),
                target_root: self.frames[t_root].name.clone(),
                source_root: self.frames[s_root].name.clone(),
            });
        }
        // Climb both sides to the common ancestor A, composing A <- source and A <- target: first
        // the deeper side to the other's depth, then both together until they meet (they do:
        // same tree).
        let (mut a, mut b) = (s, t);
        let (mut from_source, mut from_target) = (Transform::identity(), Transform::identity());
        for _ in t_depth..s_depth {
            self.climb(&mut a, &mut from_source, stamp)?;
        }
        for _ in s_depth..t_depth {
            self.climb(&mut b, &mut from_target, stamp)?;
        }
        while a != b {
            self.climb(&mut a, &mut from_source, stamp)?;
            self.climb(&mut b, &mut from_target, stamp)?;
        }
        Ok(from_target.inverse() * from_source)
    }

    /// Forgets every dynamic edge (after ROS time jumped back: its history describes a future
    /// that did not happen); static edges stay, as in tf2.
    pub fn clear(&mut self) {
        for f in &mut self.frames {
            if matches!(
                f.link,
                Some(Link {
                    samples: Samples::Dynamic(_),
                    ..
                })
            ) {
                f.link = None;
            }
        }
    }

    fn frame(&self, name: &str) -> Result<usize, LookupError> {
        self.index
            .get(name)
            .copied()
            .ok_or_else(|| LookupError::UnknownFrame { frame: name.into() })
    }

    fn intern(&mut self, name: &str) -> usize {
        if let Some(&i) = self.index.get(name) {
            return i;
        }
        self.frames.push(Frame {
            name: name.into(),
            link: None,
        });
        self.index.insert(name.into(), self.frames.len() - 1);
        self.frames.len() - 1
    }

    /// The root above frame `i` and the number of edges up to it. The tree has no loop (refused
    /// at insertion), so the walk ends within `frames.len()` steps.
    fn root(&self, mut i: usize) -> (usize, usize) {
        let mut depth = 0;
        while let Some(link) = &self.frames[i].link {
            i = link.parent;
            depth += 1;
            debug_assert!(depth <= self.frames.len(), "loop in the TF tree");
        }
        (i, depth)
    }

    /// Whether `ancestor` is `i` or above it.
    fn descends(&self, mut i: usize, ancestor: usize) -> bool {
        loop {
            if i == ancestor {
                return true;
            }
            match &self.frames[i].link {
                Some(link) => i = link.parent,
                None => return false,
            }
        }
    }

    /// One edge up from frame `*i` (which must have a parent) at `stamp`: `*acc`, a transform
    /// into `*i`, becomes the transform into its parent.
    fn climb(&self, i: &mut usize, acc: &mut Transform, stamp: Nanos) -> Result<(), LookupError> {
        let (parent, edge) = self.edge_at(*i, stamp)?;
        *acc = edge * *acc;
        *i = parent;
        Ok(())
    }

    /// Frame `i`'s parent and the transform from `i` to it at `stamp`; `i` must have a parent.
    fn edge_at(&self, i: usize, stamp: Nanos) -> Result<(usize, Transform), LookupError> {
        let link = self.frames[i]
            .link
            .as_ref()
            .expect("a frame below the common ancestor has a parent");
        let names = || {
            (
                self.frames[link.parent].name.clone(),
                self.frames[i].name.clone(),
            )
        };
        match sample_at(&link.samples, stamp, self.tolerance) {
            Ok(t) => Ok((link.parent, t)),
            Err(Gap::Before { oldest }) => {
                let (parent, child) = names();
                Err(LookupError::OlderThanBuffer {
                    parent,
                    child,
                    stamp,
                    oldest,
                })
            }
            Err(Gap::After { newest }) => {
                let (parent, child) = names();
                Err(LookupError::Extrapolation {
                    parent,
                    child,
                    stamp,
                    newest,
                    tolerance: self.tolerance,
                })
            }
        }
    }

    /// Adds a sample to frame `c`'s existing edge, of the edge's kind only.
    fn add_sample(
        &mut self,
        c: usize,
        stamp: Nanos,
        transform: Transform,
        came: Kind,
    ) -> Result<(), InsertError> {
        let link = self.frames[c].link.as_ref().expect("the child has an edge");
        let (parent, edge) = (link.parent, link.samples.kind());
        let names = |frames: &[Frame]| (frames[parent].name.clone(), frames[c].name.clone());
        if edge != came {
            let (parent, child) = names(&self.frames);
            return Err(InsertError::KindChanged {
                parent,
                child,
                edge,
                came,
            });
        }
        let (duration, capacity) = (self.duration, self.capacity);
        let link = self.frames[c].link.as_mut().expect("the child has an edge");
        let pushed = match &mut link.samples {
            Samples::Static(old) => {
                *old = transform;
                Ok(())
            }
            Samples::Dynamic(samples) => push_sample(samples, stamp, transform, duration, capacity),
        };
        pushed.map_err(|newest| {
            let (parent, child) = names(&self.frames);
            InsertError::OlderThanBuffer {
                parent,
                child,
                stamp,
                newest,
                duration,
            }
        })
    }
}

/// Puts a sample in stamp order (replacing one at the same stamp), then drops the samples that
/// left the window and those beyond `capacity`, oldest first. Refuses (with the newest stamp) a
/// sample older than the newest by more than `duration`.
fn push_sample(
    samples: &mut VecDeque<(Nanos, Transform)>,
    stamp: Nanos,
    transform: Transform,
    duration: Nanos,
    capacity: usize,
) -> Result<(), Nanos> {
    let newest = samples.back().expect("a dynamic edge keeps a sample").0;
    if stamp < newest.saturating_sub(duration) {
        return Err(newest);
    }
    let at = samples.partition_point(|&(t, _)| t < stamp);
    match samples.get_mut(at) {
        Some(s) if s.0 == stamp => s.1 = transform,
        _ => samples.insert(at, (stamp, transform)),
    }
    let start = newest.max(stamp).saturating_sub(duration);
    while samples.len() > 2 && samples[1].0 <= start {
        samples.pop_front();
    }
    while samples.len() > capacity {
        samples.pop_front();
    }
    Ok(())
}

/// The edge's transform at `stamp`: see [`TfBuffer::lookup`].
fn sample_at(samples: &Samples, stamp: Nanos, tolerance: Nanos) -> Result<Transform, Gap> {
    let samples = match samples {
        Samples::Static(t) => return Ok(*t),
        Samples::Dynamic(samples) => samples,
    };
    let (&(oldest, _), &(newest, last)) = (
        samples.front().expect("a dynamic edge keeps a sample"),
        samples.back().expect("a dynamic edge keeps a sample"),
    );
    if stamp >= newest {
        return if stamp - newest <= tolerance {
            Ok(last)
        } else {
            Err(Gap::After { newest })
        };
    }
    if stamp < oldest {
        return Err(Gap::Before { oldest });
    }
    // The first sample after the stamp; the one before it is at or before the stamp.
    let after = samples.partition_point(|&(t, _)| t <= stamp);
    let (t0, a) = samples[after - 1];
    if t0 == stamp {
        return Ok(a);
    }
    let (t1, b) = samples[after];
    Ok(a.interpolate(&b, (stamp - t0) as f64 / (t1 - t0) as f64))
}

#[cfg(test)]
mod tests;
