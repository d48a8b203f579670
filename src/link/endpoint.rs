//! The connection-string grammar, parsed in one place for the daemon, the
//! vehicle, the status client and the config check: `udpin:ADDR:PORT`,
//! `udpout:ADDR:PORT`, `tcpin:ADDR:PORT`, `tcpout:ADDR:PORT`,
//! `serial:PATH:BAUD` (the `mavlink` crate's forms).

use std::fmt;
use std::str::FromStr;

/// The transports a connection string may name.
pub const URL_SCHEMES: [&str; 5] = ["udpin", "udpout", "tcpin", "tcpout", "serial"];

/// One end of a link, as a connection string names it. The address keeps
/// its text form (`ADDR:PORT`, a host name or `[::1]:14550`): it is
/// resolved when the socket is made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    UdpIn(String),
    UdpOut(String),
    TcpIn(String),
    TcpOut(String),
    Serial { path: String, baud: u32 },
}

impl Endpoint {
    /// Parses a connection string's form (not whether it can be opened).
    pub fn parse(url: &str) -> Result<Endpoint, String> {
        let expected = "expected udpin:, udpout:, tcpin:, tcpout:, serial:";
        let Some((scheme, rest)) = url.split_once(':') else {
            return Err(format!("'{url}' has no scheme ({expected})"));
        };
        if !URL_SCHEMES.contains(&scheme) {
            return Err(format!("unknown scheme '{scheme}' ({expected})"));
        }
        // Both forms end in ":NUMBER" (port or baud); the part before may hold ':' (IPv6).
        let Some((head, tail)) = rest.rsplit_once(':') else {
            let what = if scheme == "serial" {
                "PATH:BAUD"
            } else {
                "ADDR:PORT"
            };
            return Err(format!("'{url}' is not {scheme}:{what}"));
        };
        if head.is_empty() {
            return Err(format!("'{url}' has an empty address"));
        }
        if scheme == "serial" {
            return match tail.parse::<u32>() {
                Ok(baud) if baud > 0 => Ok(Endpoint::Serial {
                    path: head.to_string(),
                    baud,
                }),
                _ => Err(format!(
                    "'{url}': baud rate '{tail}' is not a positive number"
                )),
            };
        }
        let port = tail
            .parse::<u16>()
            .map_err(|_| format!("'{url}': port '{tail}' is not a number in 0..65535"))?;
        // Port 0 makes sense only for listening (the OS picks one: tests).
        if port == 0 && scheme.ends_with("out") {
            return Err(format!("'{url}': port 0 cannot be connected to"));
        }
        let addr = rest.to_string();
        Ok(match scheme {
            "udpin" => Endpoint::UdpIn(addr),
            "udpout" => Endpoint::UdpOut(addr),
            "tcpin" => Endpoint::TcpIn(addr),
            _ => Endpoint::TcpOut(addr),
        })
    }

    /// UDP, where a peer is learnt from what it sends (not a connection).
    pub fn is_udp(&self) -> bool {
        matches!(self, Endpoint::UdpIn(_) | Endpoint::UdpOut(_))
    }
}

impl FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Endpoint::parse(s)
    }
}

/// The connection string again, as the `mavlink` crate reads it.
impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::UdpIn(a) => write!(f, "udpin:{a}"),
            Endpoint::UdpOut(a) => write!(f, "udpout:{a}"),
            Endpoint::TcpIn(a) => write!(f, "tcpin:{a}"),
            Endpoint::TcpOut(a) => write!(f, "tcpout:{a}"),
            Endpoint::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

/// Checks a connection string's form (not whether it can be opened).
pub fn check_url(url: &str) -> Result<(), String> {
    Endpoint::parse(url).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_parses_and_prints_back() {
        let cases = [
            (
                "udpin:0.0.0.0:14550",
                Endpoint::UdpIn("0.0.0.0:14550".into()),
            ),
            ("udpout:[::1]:14550", Endpoint::UdpOut("[::1]:14550".into())),
            ("tcpin:0.0.0.0:0", Endpoint::TcpIn("0.0.0.0:0".into())),
            (
                "tcpout:localhost:5760",
                Endpoint::TcpOut("localhost:5760".into()),
            ),
            (
                "serial:/dev/ttyAMA0:921600",
                Endpoint::Serial {
                    path: "/dev/ttyAMA0".into(),
                    baud: 921_600,
                },
            ),
        ];
        for (url, want) in cases {
            let got: Endpoint = url.parse().unwrap_or_else(|e| panic!("{url}: {e}"));
            assert_eq!(got, want, "{url}");
            assert_eq!(got.to_string(), url);
        }
        assert!(Endpoint::parse("udpin:0.0.0.0:1").unwrap().is_udp());
        assert!(!Endpoint::parse("tcpout:h:1").unwrap().is_udp());
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let err = |u: &str| Endpoint::parse(u).unwrap_err();
        assert_eq!(
            err("127.0.0.1"),
            "'127.0.0.1' has no scheme (expected udpin:, udpout:, tcpin:, tcpout:, serial:)"
        );
        assert_eq!(
            err("udp:1.2.3.4:5"),
            "unknown scheme 'udp' (expected udpin:, udpout:, tcpin:, tcpout:, serial:)"
        );
        assert_eq!(
            err("serial:/dev/tty"),
            "'serial:/dev/tty' is not serial:PATH:BAUD"
        );
        assert_eq!(err("tcpin::5760"), "'tcpin::5760' has an empty address");
        assert_eq!(
            err("serial:/dev/tty:0"),
            "'serial:/dev/tty:0': baud rate '0' is not a positive number"
        );
        assert_eq!(
            err("tcpout:h:70000"),
            "'tcpout:h:70000': port '70000' is not a number in 0..65535"
        );
        assert_eq!(
            err("tcpout:h:0"),
            "'tcpout:h:0': port 0 cannot be connected to"
        );
    }
}
