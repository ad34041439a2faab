//! The systems fsgslam runs, each by one name: the name the TOML files, `fsg-cli --mode`,
//! Python's `mode=` arguments and the outputs use. [`PipelineConfig::for_system`] builds a
//! system's configuration; [`PipelineConfig::system`] tells which system a configuration runs.
//!
//! [`PipelineConfig::for_system`]: crate::PipelineConfig::for_system
//! [`PipelineConfig::system`]: crate::PipelineConfig::system

use std::fmt;
use std::str::FromStr;

/// A system: which estimator runs and at which levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum System {
    /// The paper's system in local maps of 2 m under a pose graph with loop closing
    /// (hierarchical SLAM): the default, for logs of whole buildings, where one EKF map
    /// becomes inconsistent.
    #[default]
    Hierarchical,
    /// The paper's system with one EKF map: FSG-supported extraction and WLSM alternative
    /// odometry, the system of the paper's experiments.
    Paper,
    /// The baseline of the paper's Figs. 6–8: split-and-merge on raw scans and wheel odometry.
    Baseline,
}

impl System {
    /// Every system, the default first.
    pub const ALL: [System; 3] = [System::Hierarchical, System::Paper, System::Baseline];

    /// The system's one name: lower case, as in the files, on the command line and in Python.
    pub const fn name(self) -> &'static str {
        match self {
            System::Hierarchical => "hierarchical",
            System::Paper => "paper",
            System::Baseline => "baseline",
        }
    }

    /// One sentence on the system (the command line's help).
    pub const fn summary(self) -> &'static str {
        match self {
            System::Hierarchical => {
                "The paper's system in local maps under a pose graph with loop closing \
                 (hierarchical SLAM): the default, for whole buildings"
            }
            System::Paper => {
                "The paper's system with one EKF map: FSG-supported extraction and WLSM odometry"
            }
            System::Baseline => "The baseline: split-and-merge on raw scans and wheel odometry",
        }
    }

    /// Whether the system needs wheel odometry (only the baseline: it has no scan matching).
    pub const fn needs_odometry(self) -> bool {
        matches!(self, System::Baseline)
    }
}

impl fmt::Display for System {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no system's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownSystem {
    /// The name given.
    pub name: String,
}

impl fmt::Display for UnknownSystem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown system {:?}: the systems are ", self.name)?;
        for (i, s) in System::ALL.iter().enumerate() {
            let sep = match i {
                0 => "",
                i if i + 1 == System::ALL.len() => " and ",
                _ => ", ",
            };
            write!(f, "{sep}{:?}", s.name())?;
        }
        Ok(())
    }
}

impl std::error::Error for UnknownSystem {}

impl FromStr for System {
    type Err = UnknownSystem;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        System::ALL
            .into_iter()
            .find(|sys| sys.name() == s)
            .ok_or_else(|| UnknownSystem { name: s.to_owned() })
    }
}

// The command line's values and their help come from the same table as the names.
#[cfg(feature = "clap")]
impl clap::ValueEnum for System {
    fn value_variants<'a>() -> &'a [Self] {
        &System::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()).help(self.summary()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_unknown_names_are_refused_with_the_list() {
        for s in System::ALL {
            assert_eq!(s.name().parse::<System>(), Ok(s));
            assert_eq!(s.to_string(), s.name());
        }
        assert_eq!(System::default(), System::ALL[0]);
        let e = "Paper".parse::<System>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown system \"Paper\": the systems are \"hierarchical\", \"paper\" and \"baseline\""
        );
    }
}
