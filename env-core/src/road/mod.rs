//! Road inputs: ISO 8608 random profiles, the half-sine bump, and their sampling under the
//! wheels (the rear wheel sees the front profile delayed by wheelbase / speed).

pub mod bump;
pub mod iso8608;
pub mod profile;

pub use bump::{Bump, BumpSide};
pub use iso8608::SynthScratch;
pub use iso8608::{Iso8608, IsoRoad, SpectralWeighting, TrackCoherence, road_key};
pub use profile::{RoadGenerator, RoadProfile, RoadSpec, Tracks, WheelTracks};
