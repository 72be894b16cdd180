//! Where the node's DDS participant discovers and is discovered, as ROS 2 users set it.
//!
//! ROS 2 (Iron and later) reads `ROS_AUTOMATIC_DISCOVERY_RANGE`: `SUBNET` (the default:
//! multicast discovery on every interface), `LOCALHOST` (only processes of this host, over
//! loopback) or `OFF` (no automatic discovery); the older `ROS_LOCALHOST_ONLY=1` means
//! `LOCALHOST`. The node follows the same variables, so a launch file's settings apply to
//! it as to every other node. `ROS_DOMAIN_ID` (0–232, default 0) picks the DDS domain.

use muster::error::{Error, Result};
use std::net::{IpAddr, Ipv4Addr};

/// How far automatic discovery reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DiscoveryRange {
    /// Every interface of the host (multicast on the local subnets): ROS 2's default.
    #[default]
    Subnet,
    /// Loopback only: the participant announces and joins multicast on 127.0.0.1 alone,
    /// and finds the participants of this host by unicast to the well-known ports.
    Localhost,
}

impl DiscoveryRange {
    /// From `ROS_AUTOMATIC_DISCOVERY_RANGE` and `ROS_LOCALHOST_ONLY` as ROS 2 reads them;
    /// an unknown value, or `OFF` (not supported by this node), is an error naming it.
    pub fn from_env() -> Result<DiscoveryRange> {
        Self::from_values(
            std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
                .ok()
                .as_deref(),
            std::env::var("ROS_LOCALHOST_ONLY").ok().as_deref(),
        )
    }

    /// From the two variables' values (see [`DiscoveryRange::from_env`]).
    pub fn from_values(range: Option<&str>, localhost_only: Option<&str>) -> Result<Self> {
        match range.map(str::trim).filter(|s| !s.is_empty()) {
            Some(r) => r.parse(),
            None if localhost_only.map(str::trim) == Some("1") => Ok(DiscoveryRange::Localhost),
            None => Ok(DiscoveryRange::Subnet),
        }
    }

    /// The interfaces the participant may use: `None` for all.
    pub fn only_networks(self) -> Option<Vec<IpAddr>> {
        match self {
            DiscoveryRange::Subnet => None,
            DiscoveryRange::Localhost => Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]),
        }
    }
}

impl std::str::FromStr for DiscoveryRange {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_uppercase().as_str() {
            "SUBNET" | "SYSTEM_DEFAULT" => Ok(DiscoveryRange::Subnet),
            "LOCALHOST" => Ok(DiscoveryRange::Localhost),
            "OFF" => Err(Error::Invalid(
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF is not supported by muster ros2 (use LOCALHOST or SUBNET)"
                    .into(),
            )),
            other => Err(Error::Invalid(format!(
                "ROS_AUTOMATIC_DISCOVERY_RANGE={other:?}: expected SUBNET, LOCALHOST or SYSTEM_DEFAULT"
            ))),
        }
    }
}

/// The DDS domain from `ROS_DOMAIN_ID` (default 0), checked against ROS 2's range.
pub fn domain_from_env() -> Result<u16> {
    domain_from_value(std::env::var("ROS_DOMAIN_ID").ok().as_deref())
}

/// The DDS domain of a `ROS_DOMAIN_ID` value (see [`domain_from_env`]).
pub fn domain_from_value(v: Option<&str>) -> Result<u16> {
    match v.map(str::trim).filter(|s| !s.is_empty()) {
        None => Ok(0),
        Some(s) => match s.parse::<u16>() {
            Ok(d) if d <= 232 => Ok(d),
            _ => Err(Error::Invalid(format!(
                "ROS_DOMAIN_ID={s:?}: expected a domain id from 0 to 232"
            ))),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_follow_the_ros_variables() {
        let r = DiscoveryRange::from_values;
        assert_eq!(r(None, None).unwrap(), DiscoveryRange::Subnet);
        assert_eq!(
            r(Some("LOCALHOST"), None).unwrap(),
            DiscoveryRange::Localhost
        );
        assert_eq!(
            r(Some("localhost"), Some("0")).unwrap(),
            DiscoveryRange::Localhost
        );
        assert_eq!(r(None, Some("1")).unwrap(), DiscoveryRange::Localhost);
        // The newer variable wins over the deprecated one.
        assert_eq!(
            r(Some("SUBNET"), Some("1")).unwrap(),
            DiscoveryRange::Subnet
        );
        assert_eq!(r(Some(""), Some("1")).unwrap(), DiscoveryRange::Localhost);
        assert!(r(Some("OFF"), None)
            .unwrap_err()
            .to_string()
            .contains("OFF"));
        assert_eq!(r(Some("LAN"), None).unwrap_err().kind(), "invalid_input");
        assert_eq!(
            DiscoveryRange::Localhost.only_networks(),
            Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)])
        );
    }

    #[test]
    fn domains_are_those_ros_allows() {
        assert_eq!(domain_from_value(None).unwrap(), 0);
        assert_eq!(domain_from_value(Some(" 42 ")).unwrap(), 42);
        assert_eq!(domain_from_value(Some("232")).unwrap(), 232);
        assert!(domain_from_value(Some("233")).is_err());
        assert!(domain_from_value(Some("-1")).is_err());
    }
}
