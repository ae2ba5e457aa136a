import signal
import subprocess
import sys

from tests.conftest import ROOT, run_cli

NARROW = ("--baudrate", "1000000", "--protocol", "2")  # sim:// servos answer at any rate


def test_scan_lists_servos_on_a_sim_url():
    port = "sim://?ids=1,3,7&model=1060,3:1020&pos=0.5"
    proc = run_cli("scan", "--port", port, "--ids", "1-10", *NARROW)
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines()[2:]]
    assert [r[:3] for r in rows] == [["1000000", "2.0", str(i)] for i in (1, 3, 7)]
    assert rows[1][3:5] == ["XM430-W350", "(1020)"]
    assert all(r[5] == "52" for r in rows)
    assert all(abs(float(r[6]) - 0.5) < 2e-3 for r in rows)
    assert all(r[-2:] == ["no", "error"] for r in rows)


def test_scan_of_a_missing_port_exits_2_with_one_line():
    proc = run_cli("scan", "--port", "/dev/ttyUSB-missing")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert proc.stderr.startswith("trajgen: error: ") and "/dev/ttyUSB-missing" in proc.stderr


def test_scan_refuses_an_unsupported_baud_rate():
    proc = run_cli("scan", "--port", "sim://?ids=1", "--baudrate", "12345")
    assert proc.returncode == 2 and "12345" in proc.stderr and "Traceback" not in proc.stderr


def test_sim_bus_serves_a_pty_that_scan_finds():
    server = subprocess.Popen(
        [sys.executable, "-m", "trajgen", "sim-bus", "--ids", "2-4", "--model", "1020"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = server.stdout.readline().strip()
        assert path.startswith("/dev/pts/")
        proc = run_cli("scan", "--port", path, "--ids", "1-6", *NARROW)
        assert proc.returncode == 0, proc.stderr
        assert [line.split()[2] for line in proc.stdout.splitlines()[2:]] == ["2", "3", "4"]
    finally:
        server.send_signal(signal.SIGINT)
        _, err = server.communicate(timeout=10)
    assert server.returncode == 0 and "Traceback" not in err


def test_scan_lists_a_faulty_servo_with_its_error_and_keeps_going():
    port = "sim://?ids=1,2,3&fault=hwerror:2=overheat;crc:3"
    proc = run_cli("scan", "--port", port, "--ids", "1-4", *NARROW)
    assert proc.returncode == 1
    lines = proc.stdout.splitlines()[2:]
    assert [line.split()[2] for line in lines] == ["1", "2", "3"]
    assert lines[0].endswith("no error") and "error:" not in lines[0]
    assert "overheating" in lines[1] and "corrupt reply" in lines[2]
