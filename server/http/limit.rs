//! Which client a request limit counts against (the counts themselves are kept in the
//! database, `store::attempts`, so every server of an installation shares them).

use std::net::IpAddr;

/// The client behind `ip`: an IPv4 address as it is; an IPv6 address as its /64, since a
/// host is usually given a whole /64 and may send every request from a new address in it
/// (an IPv4 address mapped into IPv6 is the IPv4 one). No address (a test's client): one
/// shared key.
pub fn client(ip: Option<IpAddr>) -> String {
    match ip.map(|ip| ip.to_canonical()) {
        None => "unknown".to_owned(),
        Some(IpAddr::V4(v4)) => v4.to_string(),
        Some(IpAddr::V6(v6)) => {
            let s = v6.segments();
            format!("{:x}:{:x}:{:x}:{:x}::/64", s[0], s[1], s[2], s[3])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ipv6_addresses_of_one_64_are_one_client_and_ipv4_stays_itself() {
        let a: IpAddr = "2001:db8:1:2::1".parse().unwrap();
        let b: IpAddr = "2001:db8:1:2:ffff:1:2:3".parse().unwrap();
        let other: IpAddr = "2001:db8:1:3::1".parse().unwrap();
        assert_eq!(client(Some(a)), client(Some(b)));
        assert_eq!(client(Some(a)), "2001:db8:1:2::/64");
        assert_ne!(client(Some(a)), client(Some(other)));
        let mapped: IpAddr = "::ffff:192.0.2.7".parse().unwrap();
        assert_eq!(client(Some(mapped)), "192.0.2.7");
        assert_eq!(client(Some("192.0.2.8".parse().unwrap())), "192.0.2.8");
        assert_eq!(client(None), "unknown");
    }
}
