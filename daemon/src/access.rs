//! Who can connect: the owners and modes of the iceoryx2 shared memory the daemon has mapped,
//! read from `/proc/self/maps` and the files themselves, reported once at start-up.
//!
//! iceoryx2 0.10 fixes these modes when it is compiled (owner-only; its `dev_permissions`
//! feature opens them to everyone), so lanecastd reports them rather than setting them.

use std::collections::BTreeSet;
use std::fmt;
use std::os::unix::fs::MetadataExt;

/// The owners and permission bits of the mapped iceoryx2 files.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Access {
    pub files: usize,
    pub owners: BTreeSet<u32>,
    pub modes: BTreeSet<u32>,
}

impl Access {
    /// The iceoryx2 files (`/dev/shm/iox2_*`) mapped into this process.
    pub fn of_this_process() -> std::io::Result<Self> {
        let maps = std::fs::read_to_string("/proc/self/maps")?;
        let paths: BTreeSet<&str> = maps.lines().filter_map(iceoryx2_file).collect();
        let mut access = Self::default();
        for path in paths {
            let meta = std::fs::metadata(path)?;
            access.add(meta.uid(), meta.mode());
        }
        Ok(access)
    }

    fn add(&mut self, uid: u32, mode: u32) {
        self.files += 1;
        self.owners.insert(uid);
        self.modes.insert(mode & 0o777);
    }

    /// Whether users other than the owner (group or others) may open a file.
    pub fn shared_beyond_owner(&self) -> bool {
        self.modes.iter().any(|m| m & 0o066 != 0)
    }
}

impl fmt::Display for Access {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let modes: Vec<String> = self.modes.iter().map(|m| format!("{m:04o}")).collect();
        let owners: Vec<String> = self.owners.iter().map(u32::to_string).collect();
        write!(
            f,
            "{} shared-memory files mapped, owner uid {}, mode {}: ",
            self.files,
            owners.join(", "),
            modes.join(", ")
        )?;
        if self.files == 0 {
            write!(f, "nothing to report")
        } else if self.shared_beyond_owner() {
            write!(f, "users of the group or others can connect (iceoryx2 built with dev_permissions?)")
        } else if self.owners.iter().all(|&uid| uid == 0) {
            write!(f, "only root can connect")
        } else {
            write!(f, "only uid {} (and root) can connect", owners.join(", "))
        }
    }
}

/// The path of a `/proc/self/maps` line that maps an iceoryx2 file in `/dev/shm`, but for its
/// machine-wide node id counter (`.global_mgmt`, 0666 by design: it holds no data).
fn iceoryx2_file(line: &str) -> Option<&str> {
    let path = line.split_ascii_whitespace().nth(5)?;
    let name = path.strip_prefix("/dev/shm/")?;
    (name.starts_with("iox2_") && !name.ends_with(".global_mgmt")).then_some(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_iceoryx2_files_only() {
        let shm = "7f69-7f6a rw-s 00000000 00:1c 11   /dev/shm/iox2_0354a2_792283.data";
        assert_eq!(iceoryx2_file(shm), Some("/dev/shm/iox2_0354a2_792283.data"));
        assert_eq!(iceoryx2_file("7f69-7f6a rw-s 00000000 00:1c 11   /dev/shm/other"), None);
        assert_eq!(
            iceoryx2_file("7f69-7f6a rw-s 00000000 00:1c 11   /dev/shm/iox2_9204_node.0_10_0.global_mgmt"),
            None
        );
        assert_eq!(iceoryx2_file("7f69-7f6a r-xp 00000000 08:01 42   /usr/lib/libc.so.6"), None);
        assert_eq!(iceoryx2_file("7f69-7f6a rw-p 00000000 00:00 0"), None);
    }

    #[test]
    fn says_who_can_connect() {
        let mut owner_only = Access::default();
        owner_only.add(1000, 0o100600);
        owner_only.add(1000, 0o100600);
        assert!(!owner_only.shared_beyond_owner());
        assert_eq!(
            owner_only.to_string(),
            "2 shared-memory files mapped, owner uid 1000, mode 0600: only uid 1000 (and root) can connect"
        );
        let mut root = Access::default();
        root.add(0, 0o100600);
        assert!(root.to_string().ends_with("mode 0600: only root can connect"));
        let mut open = owner_only.clone();
        open.add(1000, 0o100666);
        assert!(open.shared_beyond_owner());
        assert!(open.to_string().contains("mode 0600, 0666: users of the group or others can connect"));
    }
}
