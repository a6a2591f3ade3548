//! The six simulated setups, after the paper's three datasets.

use std::fmt;
use std::str::FromStr;

/// A simulated setup. Names (`FromStr`, [`Scenario::name`]) are the
/// command-line spellings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// UBImpressed "Interviews": interviewer and applicant seated 2 m apart
    /// (paper Sec. 3.1), both users, one sensor each from the side.
    DyadInterview,
    /// UBImpressed "Desk": receptionist and client standing at a desk, with
    /// moments on the bill and the phone (paper Sec. 3.1).
    DyadDesk,
    /// KTH-Idiap: four people around a table, an interviewer and three
    /// students presenting projects, each a user with a sensor 0.8 m in
    /// front (paper Sec. 3.2).
    Meeting4,
    /// ManiGaze MT: 14 table markers looked at in turn on the robot's
    /// instruction (paper Sec. 3.3).
    ManipMt,
    /// ManiGaze ET: the user follows the robot's moving end-effector, which
    /// stops at 37 positions (paper Sec. 3.3).
    ManipEt,
    /// ManiGaze OM: pick-and-place of objects ordered by the robot, with
    /// grasp/release action records (paper Sec. 3.3).
    ManipOm,
}

/// Error of parsing a scenario name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scenario `{0}` (expected one of: dyad-interview, dyad-desk, meeting4, manip-mt, manip-et, manip-om)")]
pub struct UnknownScenario(pub String);

impl Scenario {
    /// Every scenario, in a fixed order.
    pub const ALL: [Scenario; 6] = [
        Scenario::DyadInterview,
        Scenario::DyadDesk,
        Scenario::Meeting4,
        Scenario::ManipMt,
        Scenario::ManipEt,
        Scenario::ManipOm,
    ];

    /// The scenario's name, e.g. `dyad-interview`.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::DyadInterview => "dyad-interview",
            Scenario::DyadDesk => "dyad-desk",
            Scenario::Meeting4 => "meeting4",
            Scenario::ManipMt => "manip-mt",
            Scenario::ManipEt => "manip-et",
            Scenario::ManipOm => "manip-om",
        }
    }

    /// Default session length in seconds, near the paper's sessions:
    /// UBImpressed interactions last 5–10 min (7 min here), KTH-Idiap
    /// meetings are one hour of which 10 min are simulated by default,
    /// ManiGaze sessions are a few minutes each (MT 14 markers ≈ 2.5 min,
    /// ET 37 stops ≈ 3.5 min, OM 11+ pick-and-place actions ≈ 4 min).
    pub fn default_duration_s(self) -> f64 {
        match self {
            Scenario::DyadInterview | Scenario::DyadDesk => 420.0,
            Scenario::Meeting4 => 600.0,
            Scenario::ManipMt => 150.0,
            Scenario::ManipEt => 210.0,
            Scenario::ManipOm => 240.0,
        }
    }

    /// True for the conversation scenarios (speech records from a VAD).
    pub fn is_conversation(self) -> bool {
        matches!(
            self,
            Scenario::DyadInterview | Scenario::DyadDesk | Scenario::Meeting4
        )
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = UnknownScenario;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scenario::ALL
            .into_iter()
            .find(|sc| sc.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| UnknownScenario(s.to_string()))
    }
}
