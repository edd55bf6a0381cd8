/*
 * Stand-in for Kinova's SDK shared library (USBCommandLayerUbuntu.so), for tests without
 * hardware. Same exported extern "C" functions and struct layouts as Kinova's headers
 * (KinovaTypes.h, Kinova.API.USBCommandLayerUbuntu.h; see docs ROBOTICS.md 4.4), so the
 * bridge's ctypes path is exercised for real.
 *
 * It behaves like the arm's DSP: ANGULAR_VELOCITY points (degrees/s) queue in a 2000-entry
 * FIFO and each is executed for one 10 ms loop; with the FIFO empty the arm stands still.
 * Time is the monotonic clock, integrated lazily on every call.
 *
 * It also models what kinova-ros's start-up copes with (kinova_comm.cpp, KinovaComm):
 * - a cold boot: every InitAPI is a freshly powered arm, which takes points only after the
 *   control API kick, StartControlAPI, then StopControlAPI, then StartControlAPI (and only
 *   while API control is held); before that SendAdvanceTrajectory succeeds but the point is
 *   dropped, logged as "p";
 * - the devices: SPRINGLINE_KINOVA_STUB_SERIALS, comma-separated serial numbers (default one
 *   arm, STUB00000001; empty: none); SetActiveDevice refuses a device not in the list;
 * - the robot type: GetQuickStatus reports SPRINGLINE_KINOVA_STUB_ROBOT_TYPE (default 8,
 *   SPHERICAL_7DOF_SERVICE, the j2s7s300);
 * - InitAPI failing: it returns SPRINGLINE_KINOVA_STUB_INIT_ERROR when that is set;
 * - velocities read back at half: GetAngularVelocity reports half of the 0..360 value.
 *
 * Every call but the polled reads is appended to the file named by SPRINGLINE_KINOVA_STUB_LOG:
 *   I <t> <code>               InitAPI (its result)
 *   R <t>                      RefresDevicesList
 *   D <t> <count>              GetDevices
 *   A <t> <serial> <code>      SetActiveDevice
 *   Q <t> <robot type>         GetQuickStatus
 *   S <t> <kicked>             StartControlAPI (1 once the arm takes points)
 *   T <t>                      StopControlAPI
 *   G <t>                      SetAngularControl
 *   P <t> <type> <v1..v7> <n>  SendAdvanceTrajectory (type, actuator values, FIFO length)
 *   p <t> <type> <v1..v7> <n>  the same, dropped by an arm that does not take points
 *   E <t>                      EraseAllTrajectories
 *   C <t>                      CloseAPI
 * SPRINGLINE_KINOVA_STUB_INIT holds the initial joint angles in degrees, comma-separated.
 *
 * Build: gcc -shared -fPIC -O2 -o libkinova_stub.so kinova_stub.c -lpthread -lm
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define NO_ERROR_KINOVA 1
#define ERROR_API_NOT_INITIALIZED 2101
#define MAX_KINOVA_DEVICE 20
#define SERIAL_LENGTH 20
#define FIFO_SIZE 2000
#define DSP_PERIOD 0.01
#define ANGULAR_VELOCITY 8
#define SPHERICAL_7DOF_SERVICE 8

typedef struct { float Actuator1, Actuator2, Actuator3, Actuator4, Actuator5, Actuator6, Actuator7; } AngularInfo;
typedef struct { float Finger1, Finger2, Finger3; } FingersPosition;
typedef struct { AngularInfo Actuators; FingersPosition Fingers; } AngularPosition;
typedef struct { float X, Y, Z, ThetaX, ThetaY, ThetaZ; } CartesianInfo;
typedef struct {
    int Type; float Delay; CartesianInfo CartesianPosition; AngularInfo Actuators;
    int HandMode; FingersPosition Fingers;
} UserPosition;
typedef struct {
    float speedParameter1, speedParameter2, speedParameter3;
    float forceParameter1, forceParameter2, forceParameter3;
    float accelerationParameter1, accelerationParameter2, accelerationParameter3;
} Limitation;
typedef struct { UserPosition Position; int LimitationsActive; int SynchroType; Limitation Limitations; } TrajectoryPoint;
typedef struct { unsigned int TrajectoryCount; float UsedPercentage; unsigned int MaxSize; } TrajectoryFIFO;
typedef struct {
    char SerialNumber[SERIAL_LENGTH]; char Model[SERIAL_LENGTH];
    int VersionMajor, VersionMinor, VersionRelease, DeviceType, DeviceID;
} KinovaDevice;

typedef struct {
    unsigned char Finger1Status, Finger2Status, Finger3Status, RetractType, RetractComplexity;
    unsigned char ControlEnableStatus, ControlActiveModule, ControlFrameType, CartesianFaultState;
    unsigned char ForceControlStatus, CurrentLimitationStatus, RobotType, RobotEdition;
    unsigned char TorqueSensorsStatus;
} QuickStatus;

/* The layouts the bridge relies on (ROBOTICS.md 4.4): fail the build if they drift. */
_Static_assert(sizeof(AngularPosition) == 40, "AngularPosition");
_Static_assert(sizeof(UserPosition) == 76, "UserPosition");
_Static_assert(sizeof(TrajectoryPoint) == 120, "TrajectoryPoint");
_Static_assert(sizeof(KinovaDevice) == 60, "KinovaDevice");
_Static_assert(sizeof(QuickStatus) == 14, "QuickStatus");

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int initialized = 0;
static double angles[7] = {189.08, 148.97, 206.26, 275.02, 189.08, 200.54, 179.91};
static double velocity[7];
static float fifo[FIFO_SIZE][7];
static int head = 0, count = 0;
static double last_tick = 0.0;
static FILE *logf = NULL;
/* The control API kick: 0 cold, 1 started, 2 started then stopped, 3 kicked (takes points). */
static int kick = 0;
static int control = 0;

static void open_log(void) {
    const char *path = getenv("SPRINGLINE_KINOVA_STUB_LOG");
    if (path && !logf) logf = fopen(path, "a");
}

/* The configured serial numbers, as GetDevices lists them; returns how many. */
static int serials(char out[MAX_KINOVA_DEVICE][SERIAL_LENGTH]) {
    const char *env = getenv("SPRINGLINE_KINOVA_STUB_SERIALS");
    char buf[512];
    strncpy(buf, env ? env : "STUB00000001", sizeof buf - 1);
    buf[sizeof buf - 1] = 0;
    int n = 0;
    for (char *tok = strtok(buf, ","); tok && n < MAX_KINOVA_DEVICE; tok = strtok(NULL, ",")) {
        strncpy(out[n], tok, SERIAL_LENGTH - 1);
        out[n][SERIAL_LENGTH - 1] = 0;
        n++;
    }
    return n;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void values(const AngularInfo *a, float out[7]) {
    out[0] = a->Actuator1; out[1] = a->Actuator2; out[2] = a->Actuator3; out[3] = a->Actuator4;
    out[4] = a->Actuator5; out[5] = a->Actuator6; out[6] = a->Actuator7;
}

static void put(AngularInfo *a, const double in[7]) {
    a->Actuator1 = in[0]; a->Actuator2 = in[1]; a->Actuator3 = in[2]; a->Actuator4 = in[3];
    a->Actuator5 = in[4]; a->Actuator6 = in[5]; a->Actuator7 = in[6];
}

/* Run the DSP loop up to the present: one FIFO entry per 10 ms, still when empty. */
static void advance(void) {
    double t = now();
    while (t - last_tick >= DSP_PERIOD) {
        if (count > 0) {
            for (int j = 0; j < 7; j++) velocity[j] = fifo[head][j];
            head = (head + 1) % FIFO_SIZE;
            count--;
        } else {
            memset(velocity, 0, sizeof velocity);
        }
        for (int j = 0; j < 7; j++) angles[j] += velocity[j] * DSP_PERIOD;
        last_tick += DSP_PERIOD;
    }
}

int InitAPI(void) {
    pthread_mutex_lock(&lock);
    open_log();
    const char *fail = getenv("SPRINGLINE_KINOVA_STUB_INIT_ERROR");
    if (fail && *fail) {
        int code = atoi(fail);
        if (logf) { fprintf(logf, "I %.6f %d\n", now(), code); fflush(logf); }
        pthread_mutex_unlock(&lock);
        return code;
    }
    const char *init = getenv("SPRINGLINE_KINOVA_STUB_INIT");
    if (init) {
        char buf[512];
        strncpy(buf, init, sizeof buf - 1);
        buf[sizeof buf - 1] = 0;
        char *tok = strtok(buf, ",");
        for (int j = 0; j < 7 && tok; j++, tok = strtok(NULL, ",")) angles[j] = atof(tok);
    }
    initialized = 1;
    kick = 0;
    control = 0;
    count = 0;
    memset(velocity, 0, sizeof velocity);
    last_tick = now();
    if (logf) { fprintf(logf, "I %.6f %d\n", last_tick, NO_ERROR_KINOVA); fflush(logf); }
    pthread_mutex_unlock(&lock);
    return NO_ERROR_KINOVA;
}

int CloseAPI(void) {
    pthread_mutex_lock(&lock);
    open_log(); /* also after a failed InitAPI */
    if (logf) { fprintf(logf, "C %.6f\n", now()); fclose(logf); logf = NULL; }
    initialized = 0;
    control = 0;
    pthread_mutex_unlock(&lock);
    return NO_ERROR_KINOVA;
}

/* Append one line "<tag> <t> <rest>" to the log. */
static void record(const char *tag, const char *rest) {
    pthread_mutex_lock(&lock);
    if (logf) { fprintf(logf, "%s %.6f%s%s\n", tag, now(), *rest ? " " : "", rest); fflush(logf); }
    pthread_mutex_unlock(&lock);
}

static int api_result(void) { return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED; }

int RefresDevicesList(void) { record("R", ""); return api_result(); }

int GetDevices(KinovaDevice devices[MAX_KINOVA_DEVICE], int *result) {
    char list[MAX_KINOVA_DEVICE][SERIAL_LENGTH];
    int n = initialized ? serials(list) : 0;
    memset(devices, 0, sizeof(KinovaDevice) * MAX_KINOVA_DEVICE);
    for (int i = 0; i < n; i++) {
        strcpy(devices[i].SerialNumber, list[i]);
        strcpy(devices[i].Model, "j2s7s300");
        devices[i].VersionMajor = 6;
        devices[i].DeviceID = i;
    }
    *result = api_result();
    char rest[16];
    snprintf(rest, sizeof rest, "%d", n);
    record("D", rest);
    return n;
}

int SetActiveDevice(KinovaDevice device) {
    char list[MAX_KINOVA_DEVICE][SERIAL_LENGTH], serial[SERIAL_LENGTH + 1];
    int n = serials(list), code = ERROR_API_NOT_INITIALIZED;
    memcpy(serial, device.SerialNumber, SERIAL_LENGTH);
    serial[SERIAL_LENGTH] = 0;
    if (initialized) {
        code = 2000; /* an unknown device */
        for (int i = 0; i < n; i++)
            if (strcmp(list[i], serial) == 0) code = NO_ERROR_KINOVA;
    }
    char rest[64];
    snprintf(rest, sizeof rest, "%s %d", serial[0] ? serial : "-", code);
    record("A", rest);
    return code;
}

int GetQuickStatus(QuickStatus *status) {
    const char *env = getenv("SPRINGLINE_KINOVA_STUB_ROBOT_TYPE");
    memset(status, 0, sizeof *status);
    status->RobotType = env && *env ? (unsigned char)atoi(env) : SPHERICAL_7DOF_SERVICE;
    char rest[16];
    snprintf(rest, sizeof rest, "%d", status->RobotType);
    record("Q", rest);
    return api_result();
}

int StartControlAPI(void) {
    pthread_mutex_lock(&lock);
    if (initialized) {
        control = 1;
        if (kick == 0 || kick == 2) kick++;
    }
    int kicked = kick == 3;
    pthread_mutex_unlock(&lock);
    record("S", kicked ? "1" : "0");
    return api_result();
}

int StopControlAPI(void) {
    pthread_mutex_lock(&lock);
    if (initialized) {
        control = 0;
        if (kick == 1) kick = 2;
    }
    pthread_mutex_unlock(&lock);
    record("T", "");
    return api_result();
}

int SetAngularControl(void) { record("G", ""); return api_result(); }

int SendAdvanceTrajectory(TrajectoryPoint point) {
    pthread_mutex_lock(&lock);
    if (!initialized) { pthread_mutex_unlock(&lock); return ERROR_API_NOT_INITIALIZED; }
    advance();
    float v[7];
    values(&point.Position.Actuators, v);
    int takes = kick == 3 && control;
    if (takes && point.Position.Type == ANGULAR_VELOCITY && count < FIFO_SIZE) {
        /* A fresh stream starts on the next DSP loop, not in the past. */
        if (count == 0 && now() - last_tick > DSP_PERIOD) last_tick = now();
        int tail = (head + count) % FIFO_SIZE;
        memcpy(fifo[tail], v, sizeof v);
        count++;
    }
    if (logf) {
        fprintf(logf, "%s %.6f %d", takes ? "P" : "p", now(), point.Position.Type);
        for (int j = 0; j < 7; j++) fprintf(logf, " %.6f", v[j]);
        fprintf(logf, " %d\n", count);
        fflush(logf);
    }
    pthread_mutex_unlock(&lock);
    return NO_ERROR_KINOVA;
}

int EraseAllTrajectories(void) {
    pthread_mutex_lock(&lock);
    advance();
    count = 0;
    memset(velocity, 0, sizeof velocity);
    if (logf) { fprintf(logf, "E %.6f\n", now()); fflush(logf); }
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}

int GetGlobalTrajectoryInfo(TrajectoryFIFO *info) {
    pthread_mutex_lock(&lock);
    advance();
    info->TrajectoryCount = count;
    info->UsedPercentage = 100.0f * count / FIFO_SIZE;
    info->MaxSize = FIFO_SIZE;
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}

int GetAngularPosition(AngularPosition *out) {
    pthread_mutex_lock(&lock);
    advance();
    memset(out, 0, sizeof *out);
    put(&out->Actuators, angles);
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}

/* Velocities in Kinova's convention, 0..180 positive and 181..360 negative, read back at
 * half, as kinova-ros finds the firmware does ("velocities reported back by firmware seem to
 * be half of actual value"): kinova-ros doubles first, then maps v > 180 to v - 360. */
int GetAngularVelocity(AngularPosition *out) {
    pthread_mutex_lock(&lock);
    advance();
    double v[7];
    for (int j = 0; j < 7; j++) v[j] = 0.5 * (velocity[j] < 0 ? velocity[j] + 360.0 : velocity[j]);
    memset(out, 0, sizeof *out);
    put(&out->Actuators, v);
    pthread_mutex_unlock(&lock);
    return initialized ? NO_ERROR_KINOVA : ERROR_API_NOT_INITIALIZED;
}
