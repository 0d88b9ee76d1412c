//! `stream`'s frames onto stdout, as raw RGBA or PNG, from a writer
//! thread that hands each frame's images back to be drawn into again
//! once they are out.
//!
//! With `--zero-copy`, where stdout is a pipe (a display pipeline reading
//! the stream, Linux), raw frames go into it by reference (`vmsplice`):
//! the pipe takes the image's pages and the reader's `read` copies from
//! them, one copy where a `write` makes two (into the pipe, out of it).
//! On this project's 2-core machine a 1280 x 720 RGBA frame then costs
//! 0.4 ms to pass instead of 1.7-3.2. The pipe may still hold the last
//! bytes of a frame when the call returns, so its images are handed back
//! only once the reader has read past them (the pipe's unread bytes,
//! `FIONREAD`). A reader that moves the pipe's pages on instead of
//! reading them (`splice`: `pv` does) would see them drawn into again,
//! which is why it is asked for, not the default. Anywhere else (a file,
//! a terminal, another system, a pipe refusing the splice) frames are
//! written.

use std::io::Write;
#[cfg(target_os = "linux")]
use std::os::fd::AsFd;

use anyhow::Result;

use super::{stdout_error, Internal};

/// A frame's images (one per eye).
pub type Images = Vec<image::RgbaImage>;

/// Writes the frames that come on `frames` to stdout (spliced into a
/// pipe with `zero_copy`) and sends each frame's images to `give_back`
/// when they may be drawn into again; ends when `frames` closes, or at the
/// first error (a closed stdout: [`super::StdoutClosed`]).
pub fn write_stream(
    frames: std::sync::mpsc::Receiver<Images>,
    give_back: std::sync::mpsc::Sender<Images>,
    png: bool,
    zero_copy: bool,
) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    #[cfg(target_os = "linux")]
    let mut pipe = (zero_copy && !png).then(splice::Pipe::default);
    #[cfg(not(target_os = "linux"))]
    let _ = zero_copy;
    #[cfg_attr(not(target_os = "linux"), allow(unused_mut))]
    for mut images in frames {
        #[cfg(target_os = "linux")]
        if let Some(p) = pipe.as_mut() {
            // Those read already go back before this one is spliced (which
            // waits for the reader): the next frame may want them.
            for images in p.read_out(stdout.as_fd())? {
                let _ = give_back.send(images);
            }
            match p.send(stdout.as_fd(), images)? {
                splice::Sent::Spliced(done) => {
                    for images in done {
                        let _ = give_back.send(images);
                    }
                    continue;
                }
                // Not a pipe: written, this frame and those after it.
                splice::Sent::Refused(back) => {
                    pipe = None;
                    images = back;
                }
            }
        }
        write_frames(&mut out, &images, png)?;
        let _ = give_back.send(images);
    }
    #[cfg(target_os = "linux")]
    if let Some(p) = pipe {
        p.finish();
    }
    Ok(())
}

/// Writes frames to the stream (raw RGBA or PNG) and flushes.
pub fn write_frames(out: &mut impl Write, images: &[image::RgbaImage], png: bool) -> Result<()> {
    for img in images {
        if png {
            let mut bytes = Vec::new();
            img.write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .map_err(|e| Internal(e.to_string()))?;
            out.write_all(&bytes).map_err(stdout_error)?;
        } else {
            out.write_all(img.as_raw()).map_err(stdout_error)?;
        }
    }
    out.flush().map_err(stdout_error)?;
    Ok(())
}

#[cfg(target_os = "linux")]
mod splice {
    use super::*;
    use nix::errno::Errno;
    use nix::fcntl::{fcntl, vmsplice, FcntlArg, SpliceFFlags};
    use std::collections::VecDeque;
    use std::io::IoSlice;
    use std::os::fd::BorrowedFd;

    /// Frames spliced into a pipe whose images may still be in it, each
    /// with the count of bytes spliced up to its end, and that count.
    #[derive(Default)]
    pub struct Pipe {
        held: VecDeque<(Images, u64)>,
        spliced: u64,
    }

    /// What became of a frame.
    pub enum Sent {
        /// Spliced; these frames' images (perhaps none yet) are out of the
        /// pipe.
        Spliced(Vec<Images>),
        /// The first splice was refused (stdout is not a pipe): nothing
        /// was sent, the frame is to be written.
        Refused(Images),
    }

    impl Pipe {
        /// Splices the frame's images into `fd`, in order.
        pub fn send(&mut self, fd: impl AsFd, images: Images) -> Result<Sent> {
            let fd = fd.as_fd();
            for img in &images {
                let mut bytes: &[u8] = img.as_raw();
                while !bytes.is_empty() {
                    match vmsplice(fd, &[IoSlice::new(bytes)], SpliceFFlags::empty()) {
                        Ok(0) => {
                            return Err(stdout_error(std::io::ErrorKind::WriteZero.into()));
                        }
                        Ok(n) => {
                            bytes = &bytes[n..];
                            self.spliced += n as u64;
                        }
                        Err(Errno::EINTR) => {}
                        // Not a pipe (EBADF), or one that takes no splice.
                        // (Only before anything was spliced: after, the
                        // reader has part of a frame.)
                        Err(Errno::EBADF | Errno::EINVAL) if self.spliced == 0 => {
                            return Ok(Sent::Refused(images));
                        }
                        Err(e) => return Err(stdout_error(std::io::Error::from(e))),
                    }
                }
            }
            self.held.push_back((images, self.spliced));
            Ok(Sent::Spliced(self.read_out(fd)?))
        }

        /// The held frames the pipe's reader has read all of: all but
        /// the bytes still in the pipe (`FIONREAD`; where that cannot be
        /// asked, at most its capacity).
        pub fn read_out(&mut self, fd: BorrowedFd<'_>) -> Result<Vec<Images>> {
            let unread = rustix::io::ioctl_fionread(fd)
                .ok()
                .or_else(|| {
                    fcntl(fd, FcntlArg::F_GETPIPE_SZ)
                        .ok()
                        .and_then(|c| u64::try_from(c).ok())
                })
                .ok_or_else(|| Internal("cannot tell what the stdout pipe holds".into()))?;
            let read = self.spliced.saturating_sub(unread);
            let mut out = Vec::new();
            while self.held.front().is_some_and(|(_, end)| *end <= read) {
                if let Some((images, _)) = self.held.pop_front() {
                    out.push(images);
                }
            }
            Ok(out)
        }

        /// At the stream's end: the images still held may be in the pipe
        /// after this process has let them go, so their memory is never
        /// given back to be reused (the process is ending).
        pub fn finish(self) {
            for (images, _) in self.held {
                std::mem::forget(images);
            }
        }
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::splice::{Pipe, Sent};
    use std::io::Read;

    /// A frame whose every byte says which frame it is.
    fn frame(k: u8, len: usize) -> super::Images {
        vec![image::RgbaImage::from_raw(len as u32 / 4, 1, vec![k; len]).unwrap()]
    }

    #[test]
    fn images_come_back_only_once_the_pipe_cannot_hold_them() {
        let (rx, tx) = nix::unistd::pipe().unwrap();
        let mut rx = std::fs::File::from(rx);
        // A 64 KiB pipe (the default) and 40 KiB frames: each frame's
        // images come back once the reader has read past them, and are
        // overwritten at once, as the frame loop would; the reader, slow,
        // must still see every frame whole.
        let len = 40 * 1024;
        let frames = 24u8;
        let reader = std::thread::spawn(move || {
            let mut seen = Vec::new();
            let mut buf = vec![0u8; len];
            for _ in 0..frames {
                std::thread::sleep(std::time::Duration::from_millis(2));
                rx.read_exact(&mut buf).unwrap();
                seen.push(buf.clone());
            }
            seen
        });
        let mut pipe = Pipe::default();
        let mut free: Vec<super::Images> = Vec::new();
        let (mut made, mut held_most) = (0, 0);
        for k in 0..frames {
            let mut images = free.pop().unwrap_or_else(|| {
                made += 1;
                frame(k, len)
            });
            images[0].fill(k);
            match pipe.send(&tx, images).unwrap() {
                Sent::Spliced(back) => {
                    for mut b in back {
                        // Drawn into again at once.
                        b[0].fill(0xee);
                        free.push(b);
                    }
                }
                Sent::Refused(_) => panic!("a pipe refused the splice"),
            }
            held_most = held_most.max(made - free.len());
        }
        pipe.finish();
        drop(tx);
        let seen = reader.join().unwrap();
        for (k, f) in seen.iter().enumerate() {
            assert!(f.iter().all(|&b| b == k as u8), "frame {k} torn");
        }
        // 64 KiB holds parts of two 40 KiB frames, and one more is being
        // spliced: at most 3 held.
        assert!(held_most <= 3, "{held_most} frames held");
        assert!(made <= 4, "{made} frames' images made");
    }

    #[test]
    fn a_file_refuses_the_splice_and_is_written() {
        let file = tempfile::tempfile().unwrap();
        let mut pipe = Pipe::default();
        assert!(matches!(
            pipe.send(&file, frame(1, 64)).unwrap(),
            Sent::Refused(_)
        ));
    }
}
