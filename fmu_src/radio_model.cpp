// Radio as a model of the shared FMI core (fmi_model.hpp): the link from the quads a receiver
// watches to its collision supervisor, with latency, packet period, Gilbert-Elliott losses,
// Gaussian noise on position and velocity and a range (docs/radio.md).
//
// Written by hand, like the plant, over a generated variable table (radio_variables.hpp, from
// quadfmi/fmu/radio.py): the controller generator traces a memoryless law y = f(t, u, p), and the
// radio's outputs are a function of its past inputs (a ring buffer of L steps of every slot's
// packets, the channel's state per slot).
//
// Per slot s and step k (fmi2DoStep(t_k, h)):
//   1. if k is a multiple of the packet period, the inputs of slot s at t_k are broadcast: the
//      packet is lost when the receiver is out of range of the sender (both positions at t_k) or
//      by the Gilbert-Elliott channel (loss probability of its state; the state then moves on);
//      else it enters ring[k mod L][s] with noise on its position and velocity;
//   2. the entry ring[(k + 1) mod L][s], sent at step k + 1 - L, arrives: when it holds a packet,
//      the held copy becomes it (arrived = true), else the old copy is kept (arrived = false);
//   3. age = t_k + h - the held copy's broadcast time.
// The outputs after the step depend only on inputs of earlier steps (latency L >= 1): no output
// has direct feedthrough. At fmi2ExitInitializationMode every slot holds its inputs at the start
// time (age 0, as if the quads had exchanged their states before take-off).
//
// Randomness is counter-based: every draw is splitmix64 of (seed, receiver, slot, step, draw),
// so a run is the same bit for bit on every platform and thread count, an FMU state needs no
// generator state, and the losses of different receivers and slots are independent. The normal
// deviates are Irwin-Hall sums of 12 uniforms (mean 0, variance 1, tails cut at 6 sigma): only
// additions, no libm function whose last bit differs between C libraries.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <type_traits>

#include "fmi_model.hpp"
#include "radio_variables.hpp"

namespace {

using namespace radio;
using quadfmi::Log;
using quadfmi::Status;

// The longest latency in steps (the ring buffer's length): 0.5 s at the paper's 1 ms step.
constexpr int kMaxLatency = 500;
constexpr int kNoiseDraws = 12;  // uniforms per Irwin-Hall normal deviate

struct Packet {
    double time;  // broadcast time
    double value[kSignals];
    std::uint32_t valid;  // 1: a packet in flight, 0: none (lost, out of range or not sent)
    std::uint32_t unused;
};

struct RadioData {
    double par[kNumParameters];  // Integer parameters as doubles
    double own[3];               // the receiver's position
    double input[kSlots][kSignals];
    double held[kSlots][kSignals];
    double held_time[kSlots];
    double age[kSlots];
    std::uint32_t arrived[kSlots];
    std::uint32_t bad[kSlots];  // the Gilbert-Elliott state of each slot's channel: 1 bad, 0 good
    std::int64_t step;          // steps done since the start
    Packet ring[kMaxLatency][kSlots];  // by step, then slot: a step's packets side by side
};
static_assert(std::is_trivially_copyable<RadioData>::value, "RadioData must be trivially copyable");

RadioData& D(void* data) { return *static_cast<RadioData*>(data); }
const RadioData& D(const void* data) { return *static_cast<const RadioData*>(data); }

double P(const RadioData& d, int parameter) { return d.par[parameter]; }
int latency(const RadioData& d) { return static_cast<int>(P(d, kLatency)); }

// The Real variable behind vr, or nullptr (Integer and Boolean variables, unknown vr).
double* real_slot(RadioData& d, unsigned vr) {
    if (vr >= static_cast<unsigned>(kNumVariables) || kVariables[vr].type != quadfmi::VarType::Real)
        return nullptr;
    if (vr < kVrOwn) return &d.par[vr - kVrParameters];
    if (vr < kVrInputs) return &d.own[vr - kVrOwn];
    if (vr < kVrHeld) return &d.input[0][0] + (vr - kVrInputs);
    if (vr < kVrAge) return &d.held[0][0] + (vr - kVrHeld);
    if (vr < kVrArrived) return &d.age[vr - kVrAge];
    return nullptr;
}
const double* real_slot(const RadioData& d, unsigned vr) { return real_slot(const_cast<RadioData&>(d), vr); }

// ---- the counter-based generator -----------------------------------------------------------

std::uint64_t splitmix64(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

// The draws of one slot's packet at one step: uniforms of a key of (seed, receiver, slot, step),
// the key made at the first draw (a link that loses nothing and adds no noise draws none).
class Draws {
public:
    Draws(const RadioData& d, int slot, std::int64_t step) : d_(d), slot_(slot), step_(step) {}

    // Uniform in [0, 1): draw number `draw` of the key, its 53 high bits.
    double uniform(unsigned draw) {
        return static_cast<double>(splitmix64(key() + 0x632be59bd9b4e019ull * (draw + 1u)) >> 11) * 0x1.0p-53;
    }

    // Whether draw number `draw` is below p, drawn only where that is not certain (a uniform in
    // [0, 1) is never below p <= 0 and always below p >= 1).
    bool below(unsigned draw, double p) { return p >= 1.0 || (p > 0.0 && uniform(draw) < p); }

    // A standard normal deviate (Irwin-Hall: the sum of 12 uniforms minus 6) from draws first...
    double normal(unsigned first) {
        double sum = 0.0;
        for (unsigned i = 0; i < kNoiseDraws; ++i) sum += uniform(first + i);
        return sum - 6.0;
    }

private:
    std::uint64_t key() {
        if (!keyed_) {
            key_ = splitmix64(static_cast<std::uint64_t>(static_cast<std::int64_t>(P(d_, kSeed))));
            key_ = splitmix64(key_ ^ static_cast<std::uint64_t>(P(d_, kReceiver)));
            key_ = splitmix64(key_ ^ static_cast<std::uint64_t>(slot_));
            key_ = splitmix64(key_ ^ static_cast<std::uint64_t>(step_));
            keyed_ = true;
        }
        return key_;
    }

    const RadioData& d_;
    int slot_;
    std::int64_t step_;
    bool keyed_ = false;
    std::uint64_t key_ = 0;
};

// ---- one step ------------------------------------------------------------------------------

// Whether slot s's packet of this step is delivered: the range, then the channel (whose state
// then moves on).
bool channel_delivers(RadioData& d, int s, Draws& draws) {
    const double* sender = d.input[s];
    const double dx = sender[kSignalX] - d.own[0], dy = sender[kSignalX + 1] - d.own[1],
                 dz = sender[kSignalX + 2] - d.own[2];
    const bool bad = d.bad[s] != 0;
    const bool lost = draws.below(0, P(d, bad ? kLossBad : kLossGood));
    d.bad[s] = bad ? (draws.below(1, P(d, kBadToGood)) ? 0u : 1u) : (draws.below(1, P(d, kGoodToBad)) ? 1u : 0u);
    return !lost && std::sqrt(dx * dx + dy * dy + dz * dz) <= P(d, kRange);
}

// Slot s's broadcast of step k into `packet` (its entry of the ring).
void broadcast(RadioData& d, int s, double t, std::int64_t k, Packet& packet) {
    Draws draws(d, s, k);
    packet.valid = channel_delivers(d, s, draws) ? 1u : 0u;
    if (!packet.valid) return;
    packet.time = t;
    std::memcpy(packet.value, d.input[s], sizeof packet.value);
    const double std_position = P(d, kNoisePosition), std_velocity = P(d, kNoiseVelocity);
    for (int axis = 0; axis < 3; ++axis) {
        if (std_position > 0.0)
            packet.value[kSignalX + axis] += std_position * draws.normal(2 + kNoiseDraws * axis);
        if (std_velocity > 0.0)
            packet.value[kSignalVx + axis] += std_velocity * draws.normal(2 + kNoiseDraws * (3 + axis));
    }
}

// Slot s's `packet` arriving (its entry of the ring, sent L steps before the next).
void receive(RadioData& d, int s, const Packet& packet) {
    d.arrived[s] = packet.valid;
    if (!packet.valid) return;
    std::memcpy(d.held[s], packet.value, sizeof d.held[s]);
    d.held_time[s] = packet.time;
}

// ---- the parameters' rules -----------------------------------------------------------------

bool check_parameters(const RadioData& d, const Log& log) {
    bool ok = true;
    auto fail = [&](const char* name, double value, const char* rule) {
        log.error("%s: invalid parameter: %s = %.17g must be %s", log.instance_name(), name, value, rule);
        ok = false;
    };
    if (!(P(d, kLatency) >= 1.0 && P(d, kLatency) <= kMaxLatency))
        fail("latency", P(d, kLatency), "a whole number of steps in [1, 500]");
    if (!(P(d, kPeriod) >= 1.0)) fail("period", P(d, kPeriod), "a whole number of steps >= 1");
    for (int p : {kGoodToBad, kBadToGood, kLossGood, kLossBad})
        if (!(P(d, p) >= 0.0 && P(d, p) <= 1.0)) fail(kVariables[kVrParameters + p].name, P(d, p), "in [0, 1]");
    for (int p : {kNoisePosition, kNoiseVelocity})
        if (!(P(d, p) >= 0.0)) fail(kVariables[kVrParameters + p].name, P(d, p), ">= 0");
    if (!(P(d, kRange) > 0.0)) fail("range", P(d, kRange), "> 0");
    if (!(P(d, kReceiver) >= 0.0)) fail("receiver", P(d, kReceiver), ">= 0");
    return ok;
}

bool all_finite(const double* v, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i)
        if (!std::isfinite(v[i])) return false;
    return true;
}

}  // namespace

namespace quadfmi {

const ModelInfo kModel = {"Radio", radio::kGuid, sizeof(RadioData), 1, nullptr};

bool model_variable(unsigned vr, VariableInfo* info) {
    if (vr >= static_cast<unsigned>(kNumVariables)) return false;
    *info = kVariables[vr];
    return true;
}

void model_reset(void* data) {
    RadioData& d = D(data);
    std::memset(&d, 0, sizeof d);
    std::memcpy(d.par, kParameterStarts, sizeof d.par);
}

Status model_get_real(void* data, const unsigned vr[], std::size_t n, double value[], const Log&) {
    const RadioData& d = D(data);
    for (std::size_t i = 0; i < n; ++i) value[i] = *real_slot(d, vr[i]);
    return Status::Ok;
}

std::size_t model_set_real_inputs(void* data, const unsigned vr[], std::size_t n, const double values[]) {
    RadioData& d = D(data);
    double* const inputs = &d.input[0][0];
    std::size_t i = 0;
    for (; i < n && std::isfinite(values[i]); ++i) {
        const unsigned input = vr[i] - kVrInputs, own = vr[i] - kVrOwn;  // wrap around below their block
        if (input < kVrHeld - kVrInputs)
            inputs[input] = values[i];
        else if (own < kVrInputs - kVrOwn)
            d.own[own] = values[i];
        else
            break;
    }
    return i;
}

std::size_t model_get_held_reals(const void* data, const unsigned vr[], std::size_t n, double values[]) {
    const RadioData& d = D(data);
    const double* const held = &d.held[0][0];
    std::size_t i = 0;
    for (; i < n; ++i) {
        const unsigned copy = vr[i] - kVrHeld, age = vr[i] - kVrAge;  // wrap around below their block
        if (copy < kVrAge - kVrHeld) {
            values[i] = held[copy];
        } else if (age < kVrArrived - kVrAge) {
            values[i] = d.age[age];
        } else {
            const double* v = real_slot(d, vr[i]);
            if (!v) break;
            values[i] = *v;
        }
    }
    return i;
}

double model_get_discrete(const void* data, unsigned vr) {
    const RadioData& d = D(data);
    return vr >= kVrArrived ? d.arrived[vr - kVrArrived] : d.par[vr - kVrParameters];
}

void model_set(void* data, unsigned vr, double value) {
    RadioData& d = D(data);
    if (vr < kVrOwn)
        d.par[vr - kVrParameters] = value;  // a parameter of any type
    else
        *real_slot(d, vr) = value;  // an input
}

Status model_initialize(void* data, double start_time, const Log& log) {
    RadioData& d = D(data);
    if (!check_parameters(d, log)) return Status::Error;
    std::memcpy(d.held, d.input, sizeof d.held);
    for (int s = 0; s < kSlots; ++s) {
        d.held_time[s] = start_time;
        d.age[s] = 0.0;
        d.arrived[s] = 0;
        d.bad[s] = 0;
    }
    for (Packet(&packets)[kSlots] : d.ring)
        for (Packet& packet : packets) packet.valid = 0;
    d.step = 0;
    return Status::Ok;
}

Status model_step(void* data, double t, double h, double*, const Log&) {
    RadioData& d = D(data);
    const std::int64_t k = d.step;
    const bool sends = k % static_cast<std::int64_t>(P(d, kPeriod)) == 0;
    Packet(&sent)[kSlots] = d.ring[k % latency(d)];
    const Packet(&arriving)[kSlots] = d.ring[(k + 1) % latency(d)];  // sent at step k + 1 - L
    for (int s = 0; s < kSlots; ++s) {
        if (sends)
            broadcast(d, s, t, k, sent[s]);
        else
            sent[s].valid = 0;
        receive(d, s, arriving[s]);
        d.age[s] = (t + h) - d.held_time[s];
    }
    d.step = k + 1;
    return Status::Ok;
}

Status model_check_state(const void* data, bool initialized, const Log& log) {
    const RadioData& d = D(data);
    bool flags_ok = d.step >= 0;
    for (int s = 0; s < kSlots; ++s) flags_ok = flags_ok && d.arrived[s] <= 1 && d.bad[s] <= 1;
    for (const Packet(&packets)[kSlots] : d.ring)
        for (const Packet& packet : packets) flags_ok = flags_ok && packet.valid <= 1;
    const bool finite = all_finite(d.par, kNumParameters) && all_finite(d.own, 3) &&
                        all_finite(&d.input[0][0], kSlots * kSignals) && all_finite(&d.held[0][0], kSlots * kSignals) &&
                        all_finite(d.held_time, kSlots) && all_finite(d.age, kSlots);
    if (!flags_ok || !finite) {
        log.error("crafted FMU state: a flag is not 0 or 1, the step count is negative, or a value is not finite");
        return Status::Error;
    }
    if (initialized && !check_parameters(d, log)) {
        log.error("crafted FMU state: its parameters do not pass the rules of fmi2ExitInitializationMode");
        return Status::Error;
    }
    return Status::Ok;
}

}  // namespace quadfmi
