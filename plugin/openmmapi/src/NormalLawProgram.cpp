// The user's normal law: a Lepton expression flattened into a thread-safe postfix program.
#include "openmmdem/internal/NormalLawProgram.h"
#include "lepton/Exception.h"
#include "lepton/Operation.h"
#include "lepton/Parser.h"
#include "openmm/OpenMMException.h"

using namespace OpenMMDem::ContactLaws;

namespace {
const char* const Names[] = {"delta", "ddelta", "R", "E", "G", "m", "e", "beta"};
}

const char* NormalLawProgram::variableName(int v) {
    return Names[v];
}

NormalLawProgram::NormalLawProgram(const std::string& expression) : expression(expression) {
    try {
        parsed = Lepton::Parser::parse(expression).optimize();
    }
    catch (const Lepton::Exception& e) {
        throw OpenMM::OpenMMException("DemForce: the normal law '" + expression + "' does not parse: " + e.what());
    }
    flatten(parsed.getRootNode(), 0);
}

void NormalLawProgram::flatten(const Lepton::ExpressionTreeNode& node, int depth) {
    if (depth + (int) node.getChildren().size() >= MaxDepth)
        throw OpenMM::OpenMMException("DemForce: the normal law '" + expression + "' is nested too deeply");
    const Lepton::Operation& op = node.getOperation();
    for (size_t k = 0; k < node.getChildren().size(); k++)
        flatten(node.getChildren()[k], depth + (int) k);
    Step s = {Step::Apply, 0.0, -1, op.getNumArguments(), &op};
    if (op.getId() == Lepton::Operation::CONSTANT) {
        s.kind = Step::Constant;
        s.value = dynamic_cast<const Lepton::Operation::Constant&>(op).getValue();
    }
    else if (op.getId() == Lepton::Operation::VARIABLE) {
        s.kind = Step::Load;
        for (int v = 0; v < NumVariables; v++)
            if (op.getName() == Names[v])
                s.slot = v;
        if (s.slot < 0)
            throw OpenMM::OpenMMException("DemForce: the normal law '" + expression + "' uses the unknown variable '" +
                                          op.getName() + "' (known: delta, ddelta, R, E, G, m, e, beta)");
    }
    else if (op.getId() == Lepton::Operation::CUSTOM)
        throw OpenMM::OpenMMException("DemForce: the normal law '" + expression + "' calls the unknown function '" +
                                      op.getName() + "'");
    program.push_back(s);
}
