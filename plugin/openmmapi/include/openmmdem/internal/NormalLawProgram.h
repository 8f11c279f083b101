#ifndef OPENMMDEM_NORMALLAWPROGRAM_H_
#define OPENMMDEM_NORMALLAWPROGRAM_H_

#include "lepton/Operation.h"
#include "lepton/ParsedExpression.h"
#include <map>
#include <string>
#include <vector>

namespace OpenMMDem {
namespace ContactLaws {

/**
 * A user's normal law (DemForce::setNormalLaw) made ready to evaluate from many threads at once.
 *
 * The expression is parsed and simplified by Lepton, then flattened into a postfix program whose
 * variables are slots of an array: evaluation walks the program with a stack on the caller's own C stack,
 * calling each Lepton Operation's const evaluate() for the arithmetic.  Nothing is shared that changes,
 * so one program serves every thread.  (Lepton's CompiledExpression is not used: it is not thread-safe,
 * and its layout in the openmm wheel's library, built with a JIT, differs from what its header declares
 * here.)
 */
class NormalLawProgram {
public:
    /** The variables of a normal law, in the order of the array evaluate() takes. */
    enum Variable { Delta = 0, DeltaDot, Radius, YoungsModulus, ShearModulus, Mass, Restitution, Beta, NumVariables };
    /** Parse `expression`; an OpenMMException names what does not parse or which variable is unknown. */
    explicit NormalLawProgram(const std::string& expression);
    double evaluate(const double* variables) const {
        double stack[MaxDepth];
        int top = 0;
        for (const Step& s : program) {
            if (s.kind == Step::Constant)
                stack[top++] = s.value;
            else if (s.kind == Step::Load)
                stack[top++] = variables[s.slot];
            else {
                top -= s.arguments;
                stack[top] = s.operation->evaluate(stack + top, noVariables);
                top++;
            }
        }
        return stack[0];
    }
    const std::string& getExpression() const { return expression; }
    static const char* variableName(int v);

private:
    static constexpr int MaxDepth = 64;
    struct Step {
        enum Kind { Constant, Load, Apply } kind;
        double value;
        int slot, arguments;
        const Lepton::Operation* operation;
    };
    void flatten(const Lepton::ExpressionTreeNode& node, int depth);
    std::string expression;
    Lepton::ParsedExpression parsed;
    std::vector<Step> program;
    std::map<std::string, double> noVariables;
};

} // namespace ContactLaws
} // namespace OpenMMDem

#endif
