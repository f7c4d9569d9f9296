//! Which `.mcap` files make up a bag: a single file, or a rosbag2 folder (the files listed
//! under `relative_file_paths` in its `metadata.yaml`, else every `*.mcap` in it, by name).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The `.mcap` files of the bag at `path` (a file, a rosbag2 folder, or its `metadata.yaml`).
pub fn bag_files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        let is_yaml = path.extension().is_some_and(|e| e == "yaml" || e == "yml");
        if !is_yaml {
            return Ok(vec![path.to_path_buf()]);
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        return files_from_metadata(path, dir);
    }
    if !path.is_dir() {
        return Err(Error::io(path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such bag file or folder")));
    }
    let metadata = path.join("metadata.yaml");
    if metadata.is_file() {
        return files_from_metadata(&metadata, path);
    }
    all_mcap_in(path)
}

fn all_mcap_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::layout(dir, "no .mcap files in this folder (is it a rosbag2 bag with MCAP storage?)"));
    }
    Ok(files)
}

fn files_from_metadata(metadata: &Path, dir: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(metadata).map_err(|e| Error::io(metadata, e))?;
    let listed = relative_file_paths(&text);
    if listed.is_empty() {
        return all_mcap_in(dir);
    }
    let mut files = Vec::with_capacity(listed.len());
    for (line, name) in listed {
        let file = dir.join(&name);
        if !file.is_file() {
            return Err(Error::parse(
                metadata,
                line,
                format!("lists bag file {name}, which is missing from {}", dir.display()),
            ));
        }
        if file.extension().is_some_and(|e| e == "mcap") {
            files.push(file);
        } else {
            return Err(Error::parse(
                metadata,
                line,
                format!("bag file {name} is not MCAP (only MCAP storage is read)"),
            ));
        }
    }
    Ok(files)
}

/// The `relative_file_paths:` list of a rosbag2 `metadata.yaml`, with 1-based line numbers.
fn relative_file_paths(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut key_indent: Option<usize> = None;
    for (i, line) in text.lines().enumerate() {
        let indent = line.len() - line.trim_start().len();
        let trimmed = line.trim();
        match key_indent {
            None => {
                if trimmed == "relative_file_paths:" {
                    key_indent = Some(indent);
                } else if let Some(rest) = trimmed.strip_prefix("relative_file_paths:") {
                    // Flow style: relative_file_paths: [a.mcap, b.mcap]
                    let inner = rest.trim().trim_start_matches('[').trim_end_matches(']');
                    out.extend(inner.split(',').map(unquote).filter(|s| !s.is_empty()).map(|s| (i + 1, s)));
                    return out;
                }
            }
            Some(k) => {
                if trimmed.is_empty() {
                    continue;
                }
                match trimmed.strip_prefix("- ") {
                    Some(item) if indent >= k => out.push((i + 1, unquote(item))),
                    _ => break,
                }
            }
        }
    }
    out
}

fn unquote(s: &str) -> String {
    s.trim().trim_matches(|c| c == '\'' || c == '"').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_lists_files_in_block_and_flow_style() {
        let text = "rosbag2_bagfile_information:\n  files:\n  - path: x.mcap\n  relative_file_paths:\n  - a_0.mcap\n  - 'a_1.mcap'\n  ros_distro: humble\n";
        let names: Vec<String> = relative_file_paths(text).into_iter().map(|x| x.1).collect();
        assert_eq!(names, ["a_0.mcap", "a_1.mcap"]);
        let flow = "relative_file_paths: [b.mcap, \"c.mcap\"]\n";
        let names: Vec<String> = relative_file_paths(flow).into_iter().map(|x| x.1).collect();
        assert_eq!(names, ["b.mcap", "c.mcap"]);
    }
}
