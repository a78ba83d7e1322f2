//! `--shard i/n`: splitting one collection run across processes or machines.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Shard `index` of `count`: the work items whose index is congruent to
/// `index` modulo `count` (round-robin), so every item belongs to exactly one
/// shard and the shards' sizes differ by at most one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Shard {
    index: u32,
    count: u32,
}

impl Shard {
    /// The whole job as one shard, `0/1`.
    pub const FULL: Shard = Shard { index: 0, count: 1 };

    /// Shard `index` of `count`; an error unless `0 <= index < count`.
    pub fn new(index: u32, count: u32) -> Result<Self> {
        let input = format!("{index}/{count}");
        if count == 0 {
            return Err(Error::Shard {
                input,
                detail: "the shard count n must be at least 1".into(),
            });
        }
        if index >= count {
            return Err(Error::Shard {
                input,
                detail: format!("the shard index {index} must be smaller than the count {count}"),
            });
        }
        Ok(Self { index, count })
    }

    /// The shard index `i`.
    pub fn index(self) -> u32 {
        self.index
    }

    /// The number of shards `n`.
    pub fn count(self) -> u32 {
        self.count
    }

    /// True for `0/1`.
    pub fn is_full(self) -> bool {
        self.count == 1
    }

    /// True if work item `item_index` belongs to this shard (round-robin:
    /// `item_index % n == i`).
    pub fn contains(self, item_index: u64) -> bool {
        item_index % u64::from(self.count) == u64::from(self.index)
    }

    /// The items of `0..total` that belong to this shard, in increasing order.
    pub fn items(self, total: u64) -> impl Iterator<Item = u64> {
        (u64::from(self.index)..total).step_by(self.count as usize)
    }
}

impl Default for Shard {
    fn default() -> Self {
        Self::FULL
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let err = |detail: &str| Error::Shard {
            input: s.to_string(),
            detail: detail.to_string(),
        };
        let (i, n) = s.trim().split_once('/').ok_or_else(|| err("missing `/`"))?;
        let i: u32 = i
            .trim()
            .parse()
            .map_err(|_| err("the shard index i is not a non-negative integer"))?;
        let n: u32 = n
            .trim()
            .parse()
            .map_err(|_| err("the shard count n is not a non-negative integer"))?;
        Shard::new(i, n).map_err(|e| match e {
            Error::Shard { detail, .. } => Error::Shard {
                input: s.to_string(),
                detail,
            },
            other => other,
        })
    }
}

impl TryFrom<String> for Shard {
    type Error = Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl From<Shard> for String {
    fn from(s: Shard) -> String {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_valid_shards() {
        assert_eq!("0/1".parse::<Shard>().unwrap(), Shard::FULL);
        let s: Shard = "2/3".parse().unwrap();
        assert_eq!((s.index(), s.count()), (2, 3));
        assert_eq!(s.to_string(), "2/3");
        assert_eq!(
            " 1 / 4 ".parse::<Shard>().unwrap(),
            Shard::new(1, 4).unwrap()
        );
    }

    #[test]
    fn rejects_invalid_shards_with_clear_messages() {
        for (input, needle) in [
            ("0/0", "at least 1"),
            ("3/2", "must be smaller than the count 2"),
            ("2/2", "must be smaller"),
            ("x", "missing `/`"),
            ("x/2", "index i is not"),
            ("1/y", "count n is not"),
            ("-1/2", "index i is not"),
            ("", "missing `/`"),
        ] {
            let e = input.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains(needle), "{input}: {e}");
            assert!(e.contains(&format!("`{input}`")), "{input}: {e}");
        }
    }

    #[test]
    fn round_robin_partitions_items() {
        let n = 3;
        let shards: Vec<Shard> = (0..n).map(|i| Shard::new(i, n).unwrap()).collect();
        for item in 0..20u64 {
            let owners: Vec<u32> = shards
                .iter()
                .filter(|s| s.contains(item))
                .map(|s| s.index())
                .collect();
            assert_eq!(owners, vec![(item % 3) as u32]);
        }
        assert_eq!(shards[1].items(8).collect::<Vec<_>>(), vec![1, 4, 7]);
        assert!(Shard::FULL.contains(12345));
    }

    #[test]
    fn serde_uses_the_i_n_string() {
        let s = Shard::new(1, 4).unwrap();
        assert_eq!(serde_json::to_string(&s).unwrap(), "\"1/4\"");
        assert_eq!(serde_json::from_str::<Shard>("\"1/4\"").unwrap(), s);
        assert!(serde_json::from_str::<Shard>("\"4/4\"").is_err());
    }
}
