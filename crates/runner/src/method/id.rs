//! The identity of a method: its name, parsed in one place, and what it
//! needs. (A leaf module: the error type and the run layout name methods.)

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A method of Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Elast,
    /// ELAST with Table 4's settings unchanged: the runner's deviations off
    /// ([`elast::Variant::Paper`]). Not a Table 1 row; for comparison.
    ElastPaper,
    /// ELAST with real-time replanning: the runner's settings, each replan
    /// re-rooting the previous tree ([`elast::Variant::RealTime`]). Not a
    /// Table 1 row; beyond the paper.
    ElastRt,
    CpcCem,
    /// CPC-CEM's CEM on the mean of ELAST's dynamics ensemble instead of
    /// `h_f` (the paper does not say which latent model its CEM rolls
    /// out). Not a Table 1 row; for comparison.
    CpcCemEnsemble,
    CpcBc,
    Htm,
    VisualBc,
    Random,
    Oracle,
}

impl Method {
    /// The methods of Table 1, in its row order (ours first, the oracle
    /// last): what a grid runs unless told otherwise.
    pub const TABLE1: [Method; 7] = [
        Method::Elast,
        Method::CpcCem,
        Method::CpcBc,
        Method::Htm,
        Method::VisualBc,
        Method::Random,
        Method::Oracle,
    ];

    /// The methods the runner knows besides Table 1's.
    pub const EXTRA: [Method; 3] = [Method::ElastPaper, Method::ElastRt, Method::CpcCemEnsemble];

    /// Every method the runner knows.
    pub fn all() -> impl Iterator<Item = Method> {
        Method::TABLE1.into_iter().chain(Method::EXTRA)
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Elast => "elast",
            Method::ElastPaper => "elast-paper",
            Method::ElastRt => "elast-rt",
            Method::CpcCem => "cpc-cem",
            Method::CpcCemEnsemble => "cpc-cem-ensemble",
            Method::CpcBc => "cpc-bc",
            Method::Htm => "htm",
            Method::VisualBc => "visual-bc",
            Method::Random => "random",
            Method::Oracle => "oracle",
        }
    }

    /// Whether the method acts with a trained model.
    pub fn needs_model(self) -> bool {
        !matches!(self, Method::Random | Method::Oracle)
    }

    /// Whether it runs on the ELAST checkpoint (encoder `phi` and its heads).
    pub fn uses_elast_model(self) -> bool {
        matches!(
            self,
            Method::Elast
                | Method::ElastPaper
                | Method::ElastRt
                | Method::CpcCem
                | Method::CpcCemEnsemble
                | Method::CpcBc
        )
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A method name the runner does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method '{name}'; known: {known}")]
pub struct UnknownMethod {
    pub name: String,
    pub known: String,
}

impl FromStr for Method {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Method, UnknownMethod> {
        Method::all()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownMethod {
                name: s.to_string(),
                known: Method::all()
                    .map(Method::name)
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every method is parsed back from the name its records and tables
    /// write, and no two share a name; an unknown name lists the known.
    #[test]
    fn every_method_name_parses_back_to_its_method() {
        let mut names = std::collections::BTreeSet::new();
        for m in Method::all() {
            assert_eq!(m.name().parse::<Method>(), Ok(m));
            assert!(names.insert(m.name()), "two methods named {}", m.name());
            let json = serde_json::to_string(&m).expect("serializes");
            assert_eq!(json, format!("\"{}\"", m.name()), "serde's name");
        }
        let err = "cpc-cem-ens".parse::<Method>().expect_err("unknown");
        assert!(err.known.contains("cpc-cem-ensemble"), "{err}");
    }
}
