//! The sampling on the wire: the core's [`SamplingKind`] as the protobuf [`Sampling`] that a job spec and a job's
//! status carry, and back.

use farm_core::scene::SamplingKind;

use crate::pb::Sampling;

impl From<SamplingKind> for Sampling {
    fn from(kind: SamplingKind) -> Sampling {
        match kind {
            SamplingKind::Grid => Sampling::Grid,
            SamplingKind::Adaptive => Sampling::Adaptive,
        }
    }
}

impl From<Sampling> for SamplingKind {
    fn from(sampling: Sampling) -> SamplingKind {
        match sampling {
            Sampling::Grid => SamplingKind::Grid,
            Sampling::Adaptive => SamplingKind::Adaptive,
        }
    }
}

/// The sampling a message's `sampling` field names; `None` for a value this version does not know.
pub fn from_wire(sampling: i32) -> Option<SamplingKind> {
    Sampling::try_from(sampling).ok().map(SamplingKind::from)
}

/// The field value for a sampling.
pub fn to_wire(kind: SamplingKind) -> i32 {
    Sampling::from(kind).into()
}

#[cfg(test)]
mod tests {
    use farm_core::scene::SamplingKind;

    use super::{from_wire, to_wire};

    #[test]
    fn every_sampling_comes_back_and_an_unknown_value_is_none() {
        for kind in [SamplingKind::Grid, SamplingKind::Adaptive] {
            assert_eq!(from_wire(to_wire(kind)), Some(kind));
        }
        assert_eq!(to_wire(SamplingKind::Grid), 0, "the grid is the default an older peer's message reads as");
        assert_eq!(from_wire(7), None);
    }
}
