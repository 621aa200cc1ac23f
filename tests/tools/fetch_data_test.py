#!/usr/bin/env python3
"""tools/fetch-data against a loopback HTTP server on 127.0.0.1.

The server serves what the test builds from tests/fixtures/fetch-data/files/
(alpha as a zip archive, beta as plain files), checked against that folder's
own catalog and manifest; FACESTREAM_DATA_MIRROR points fetch-data at it. No
request leaves the machine. Run one case: fetch_data_test.py FetchData.test_good_run
"""
import http.server
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import unittest
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FETCH = REPO / "tools" / "fetch-data"
FIXTURES = REPO / "tests" / "fixtures" / "fetch-data"
CATALOG = FIXTURES / "datasets.json"


def build_downloads(folder):
    """{url path: bytes}: alpha.zip packed from the fixture files (in a subfolder, as publishers do), beta's files."""
    archive = folder / "alpha.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for name in ("one.txt", "two.txt"):
            z.write(FIXTURES / "files" / "alpha" / name, f"alpha-1.0/{name}")
    downloads = {"/alpha/alpha.zip": archive.read_bytes()}
    for name in ("a.txt", "data.txt"):
        downloads[f"/beta/{name}"] = (FIXTURES / "files" / "beta" / name).read_bytes()
    return downloads


class Handler(http.server.BaseHTTPRequestHandler):
    """Serves server.downloads with Range support; server.faults[path] injects one failure mode."""

    def log_message(self, *args):
        pass

    def do_GET(self):
        server = self.server
        with server.lock:
            server.requests.append((self.path, self.headers.get("Range")))
            fault = server.faults.get(self.path)
            if fault == "truncate-once":
                del server.faults[self.path]
        if fault == "stall":
            server.release.wait(30)  # sends nothing until the test ends
            return
        body = server.downloads.get(self.path)
        if body is None or fault == "404":
            self.send_error(404, "Not Found")
            return
        if fault == "corrupt":
            body = body[:-2] + b"X\n"
        start = 0
        match = re.fullmatch(r"bytes=(\d+)-", self.headers.get("Range") or "")
        if match:
            start = int(match.group(1))
            if start >= len(body):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(body)}")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
        else:
            self.send_response(200)
        self.send_header("Content-Length", str(len(body) - start))
        self.end_headers()
        if fault == "truncate-once":
            # Half the body, then the connection breaks.
            self.wfile.write(body[start:start + (len(body) - start) // 2])
            self.wfile.flush()
            self.connection.shutdown(socket.SHUT_RDWR)
            self.close_connection = True
            return
        self.wfile.write(body[start:])


class FetchData(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="fetch-data-test-")
        self.dir = Path(self.tmp.name)
        self.data = self.dir / "data"
        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.server.downloads = build_downloads(self.dir)
        self.server.faults = {}
        self.server.requests = []
        self.server.lock = threading.Lock()
        self.server.release = threading.Event()
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        self.mirror = f"http://127.0.0.1:{self.server.server_address[1]}"

    def tearDown(self):
        self.server.release.set()
        self.server.shutdown()
        self.server.server_close()
        self.tmp.cleanup()

    def fetch(self, *args, mirror=True):
        env = dict(os.environ)
        env.pop("FACESTREAM_DATA", None)
        env.pop("FACESTREAM_DATA_MIRROR", None)
        if mirror:
            env["FACESTREAM_DATA_MIRROR"] = self.mirror
        run = subprocess.run([sys.executable, str(FETCH), "--catalog", str(CATALOG), "--data", str(self.data), *args],
                             env=env, capture_output=True, text=True, timeout=60)
        print(run.stdout, run.stderr, sep="\n")
        return run

    def assert_in_place(self, dataset, names):
        for name in names:
            self.assertEqual((self.data / dataset / name).read_bytes(),
                             (FIXTURES / "files" / dataset / name).read_bytes(), f"{dataset}/{name}")

    def requests_for(self, path):
        return [r for r in self.server.requests if r[0] == path]

    def test_good_run(self):
        run = self.fetch()
        self.assertEqual(run.returncode, 0)
        self.assert_in_place("alpha", ["one.txt", "two.txt"])
        self.assert_in_place("beta", ["a.txt", "data.txt"])
        for text in ("alpha licence: test terms", "alpha citation: cite the test", "beta licence: test terms",
                     "beta citation: cite the test"):
            self.assertIn(text, run.stdout)
        self.assertLess(run.stdout.index("alpha licence"), run.stdout.index("alpha: 2 files verified"))
        self.assertIn("beta/data.txt [####################] 100.0%", run.stderr)  # the progress bar
        self.assertFalse((self.data / ".fetch-data").exists(), "downloads are removed once all is in place")
        served = len(self.server.requests)
        self.assertEqual(served, 3)
        again = self.fetch()  # idempotent: only verifies
        self.assertEqual(again.returncode, 0)
        self.assertEqual(len(self.server.requests), served, "a second run downloads nothing")
        self.assertIn("alpha: 2 files verified in", again.stdout)
        self.assertNotIn("licence", again.stdout)

    def test_truncated_download_is_resumed(self):
        self.server.faults["/beta/data.txt"] = "truncate-once"
        run = self.fetch()
        self.assertEqual(run.returncode, 0)
        self.assert_in_place("beta", ["a.txt", "data.txt"])
        size = len(self.server.downloads["/beta/data.txt"])
        self.assertEqual(self.requests_for("/beta/data.txt"), [("/beta/data.txt", None),
                                                               ("/beta/data.txt", f"bytes={size // 2}-")])
        self.assertIn(f"ended after {size // 2} of {size} bytes; resuming", run.stderr)

    def test_interrupted_run_resumes_from_its_partial_download(self):
        staging = self.data / ".fetch-data" / "downloads" / "beta"
        staging.mkdir(parents=True)
        (staging / "data.txt.part").write_bytes(self.server.downloads["/beta/data.txt"][:1000])
        run = self.fetch()
        self.assertEqual(run.returncode, 0)
        self.assert_in_place("beta", ["data.txt"])
        self.assertEqual(self.requests_for("/beta/data.txt"), [("/beta/data.txt", "bytes=1000-")])

    def test_corrupted_file_is_rejected_by_name(self):
        self.server.faults["/beta/a.txt"] = "corrupt"
        run = self.fetch()
        self.assertEqual(run.returncode, 1)
        self.assertRegex(run.stderr, r"beta/a\.txt: SHA-256 [0-9a-f]{64} differs from the manifest's [0-9a-f]{64} "
                                     r"\(from http://127\.0\.0\.1:\d+/beta/a\.txt\)")
        self.assertIn("what to do: run tools/fetch-data again", run.stderr)
        self.assertFalse((self.data / "beta").exists(), "a dataset that fails verification is not put in place")
        self.assert_in_place("alpha", ["one.txt", "two.txt"])
        # The bad download was removed: the next run (now served right) fetches it afresh.
        del self.server.faults["/beta/a.txt"]
        self.assertEqual(self.fetch().returncode, 0)
        self.assert_in_place("beta", ["a.txt", "data.txt"])

    def test_missing_file_is_a_clear_error(self):
        self.server.faults["/alpha/alpha.zip"] = "404"
        run = self.fetch()
        self.assertEqual(run.returncode, 1)
        self.assertIn(f"alpha/alpha.zip: could not download alpha.zip", run.stderr)
        self.assertIn(f"{self.mirror}/alpha/alpha.zip answered HTTP 404", run.stderr)
        self.assertIn("what to do:", run.stderr)
        self.assertFalse((self.data / "alpha").exists())
        self.assert_in_place("beta", ["a.txt"])  # the other dataset is still fetched

    def test_stalled_server_times_out_with_a_clear_error(self):
        self.server.faults["/beta/a.txt"] = "stall"
        run = self.fetch("--timeout-s", "0.5")
        self.assertEqual(run.returncode, 1)
        self.assertIn(f"beta/a.txt: could not download a.txt", run.stderr)
        self.assertIn(f"{self.mirror}/beta/a.txt sent nothing for 0.5 s", run.stderr)
        self.assertIn("what to do:", run.stderr)
        self.assertFalse((self.data / "beta").exists())

    def test_from_dir_needs_no_network(self):
        offline = self.dir / "downloads"
        offline.mkdir()
        (offline / "alpha.zip").write_bytes(self.server.downloads["/alpha/alpha.zip"])
        (offline / "beta").mkdir()
        for name in ("a.txt", "data.txt"):
            (offline / "beta" / name).write_bytes(self.server.downloads[f"/beta/{name}"])
        run = self.fetch("--from", str(offline), mirror=False)
        self.assertEqual(run.returncode, 0)
        self.assert_in_place("alpha", ["one.txt", "two.txt"])
        self.assert_in_place("beta", ["a.txt", "data.txt"])
        self.assertEqual(self.server.requests, [])
        self.assertIn("from:      --from", run.stdout)

    def test_from_dir_names_what_is_missing(self):
        offline = self.dir / "downloads"
        offline.mkdir()
        run = self.fetch("--from", str(offline), mirror=False)
        self.assertEqual(run.returncode, 1)
        self.assertIn(f"alpha/alpha.zip: alpha.zip is not in {offline}", run.stderr)
        self.assertEqual(self.server.requests, [])

    def test_fresh_clone_fills_its_empty_default_root_from_the_mirror(self):
        # What tools/demo and tools/test do on a fresh clone: no --data, no
        # FACESTREAM_DATA, `--only-missing`, and a clone whose ../shared does
        # not exist. The copy of the script makes dir/clone the repository, so
        # the default root is dir/shared/data.
        clone_tools = self.dir / "clone" / "tools"
        clone_tools.mkdir(parents=True)
        (clone_tools / "fetch-data").write_bytes(FETCH.read_bytes())
        default_root = self.dir / "shared" / "data"
        env = {k: v for k, v in os.environ.items() if k != "FACESTREAM_DATA"}
        env["FACESTREAM_DATA_MIRROR"] = self.mirror
        command = [sys.executable, str(clone_tools / "fetch-data"), "--catalog", str(CATALOG), "--only-missing"]
        run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=60)
        print(run.stdout, run.stderr, sep="\n")
        self.assertEqual(run.returncode, 0)
        self.assertIn(f"all datasets in place under {default_root}", run.stdout)
        self.data = default_root
        self.assert_in_place("alpha", ["one.txt", "two.txt"])
        self.assert_in_place("beta", ["a.txt", "data.txt"])
        self.assertEqual(sorted(path for path, _ in self.server.requests),
                         ["/alpha/alpha.zip", "/beta/a.txt", "/beta/data.txt"])
        served = len(self.server.requests)
        again = subprocess.run(command, env=env, capture_output=True, text=True, timeout=60)
        self.assertEqual(again.returncode, 0)
        self.assertEqual(len(self.server.requests), served, "--only-missing leaves datasets in place alone")

    def test_never_writes_into_the_repository(self):
        inside = REPO / "build" / "fetch-data-test-must-not-exist"
        run = subprocess.run([sys.executable, str(FETCH), "--catalog", str(CATALOG), "--data", str(inside)],
                             capture_output=True, text=True, timeout=60)
        self.assertEqual(run.returncode, 2)
        self.assertIn("is inside the repository", run.stderr)
        self.assertFalse(inside.exists())


if __name__ == "__main__":
    unittest.main()
